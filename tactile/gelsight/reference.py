"""The stored reference output of the shipped wrench CNN (a regression check for the checkpoint).

``python -m tactile.gelsight.reference [DIR]`` renders three fixed, noise-free presses, runs the
checkpoint and adjustment in ``DIR`` (default ``data/gelsight``) on them and writes
``DIR/reference_output.json``; the tests recompute the outputs and compare.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from tactile.files import write_json_atomic
from tactile.gelsight.optics import OpticalConfig, render, render_reference
from tactile.sim.gelsight_press import PRESS_PAD, PressLoad, simulate_press
from tactile.sim.indenters import Indenter, Part

CASES = (
    ("sphere, straight press", Indenter("sphere", (Part("sphere", (4e-3, 0, 0), (0, 0, 4e-3)),)),
     PressLoad(3.0)),
    ("sphere, shear +x, off centre", Indenter("sphere", (Part("sphere", (3e-3, 0, 0), (0, 0, 3e-3)),)),
     PressLoad(2.0, (0.8, 0.0), 0.0, (3e-3, -2e-3))),
    ("box, twist", Indenter("box", (Part("box", (3e-3, 2e-3, 2e-3), (0, 0, 2e-3)),)),
     PressLoad(4.0, (0.0, -0.5), 4e-3, (-2e-3, 1e-3))),
)


def reference_inputs() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Images (3, 240, 320, 3) uint8, references (3, 240, 320, 3) uint8 and simulator
    wrenches (3, 6) N, N*m of the fixed cases, rendered without noise."""
    pad = PRESS_PAD
    optics = replace(OpticalConfig(), noise=0.0)
    rng = np.random.default_rng(0)
    images, references, wrenches = [], [], []
    for _, indenter, load in CASES:
        frame = simulate_press(indenter, load, rng, pad)
        images.append(render(frame.height_map, frame.wrench, pad.geometry, optics, rng))
        references.append(render_reference(pad.geometry, optics, rng))
        wrenches.append(frame.wrench)
    return np.stack(images), np.stack(references), np.stack(wrenches)


def main(directory: Path) -> Path:
    from tactile.gelsight.adjustment import load_adjustment
    from tactile.gelsight.network import load_checkpoint

    model, _ = load_checkpoint(directory / "wrench_cnn.pt")
    adjustment = load_adjustment(directory / "adjustment.json")
    images, references, wrenches = reference_inputs()
    raw = model.predict(images, references)
    payload = {"format_version": 1, "cases": [name for name, _, _ in CASES], "simulator_wrench": wrenches.tolist(),
               "cnn_output": raw.tolist(), "adjusted_output": adjustment.apply(raw).tolist(),
               "command": "python -m tactile.gelsight.reference " + str(directory)}
    return write_json_atomic(directory / "reference_output.json", payload, indent=1)


if __name__ == "__main__":
    from tactile.commands import default_checkpoint_dir

    print(main(Path(sys.argv[1]) if len(sys.argv) > 1 else default_checkpoint_dir()))

"""GelSight Mini speed figures, on one CPU core: optical rendering, the CNN, the pad simulation.

Targets (issue 4): rendering one image and running the CNN on one image each under 10 ms
median; the pad simulation (height map by ray casting, mask, points, wrench) under 1 ms per
sensor per step. Both gel models are timed (``GelSightPadConfig.gel_model``): the box gel (the
pad default, used by the manipulation environments) and the taxel gel (the dataset presses),
the latter also under a flat 8 x 8 mm face, its worst case. Run: ``python bench/bench_gelsight.py``.
"""

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import cv2
import mujoco
import numpy as np
import torch

from tactile.gelsight.contact import contact_mask
from tactile.gelsight.network import load_checkpoint
from tactile.gelsight.optics import OpticalConfig, render, render_reference
from tactile.gelsight.pipeline import DEFAULT_CHECKPOINT, GelSightPipeline
from tactile.sim.gelsight_pad import GelSightPad, GelSightPadConfig
from tactile.sim.gelsight_press import PAD, PRESS_PAD, PressConfig, PressLoad, build_press_model, simulate_press
from tactile.sim.indenters import Indenter, Part, random_indenter

REPEATS = 200


def median_ms(function, repeats=REPEATS) -> float:
    """Median wall time of ``function()`` in ms, after a few warm-up calls."""
    return 1e3 * common.median_seconds(function, repeats, warmup=5)


def main() -> None:
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    pad_config = GelSightPadConfig()
    geometry = pad_config.geometry
    indenter = random_indenter("sphere", rng)
    load = PressLoad(3.0, (0.5, 0.2), 2e-3, (2e-3, -1e-3))
    frame = simulate_press(indenter, load, rng)
    optics = OpticalConfig()
    image = render(frame.height_map, frame.wrench, geometry, optics, rng)
    reference = render_reference(geometry, optics, rng)

    def pressed(indenter, config, depth):
        model = build_press_model(indenter, config, PressConfig())
        data = mujoco.MjData(model)
        data.qpos[model.joint("slide_z").qposadr[0]] = -depth
        mujoco.mj_forward(model, data)
        pad = GelSightPad(model, PAD, config)
        in_contact = pad.frame(data, rng).mask.sum()
        assert in_contact > 0, "the benchmark state must have the indenter pressed into the gel"
        return model, data, pad, in_contact

    model, data, pad, in_contact = pressed(indenter, pad_config, 0.6e-3)
    tmodel, tdata, tpad, _ = pressed(indenter, PRESS_PAD, 0.6e-3)
    flat = Indenter("box", (Part("box", (4e-3, 4e-3, 2e-3), (0, 0, 2e-3)),))
    fmodel, fdata, fpad, _ = pressed(flat, PRESS_PAD, 0.3e-3)
    def step_pressed(model, data):
        """One mj_step from the pressed state (restored each time: unloaded, it would spring back)."""
        state = data.qpos.copy()

        def step():
            data.qpos[:] = state
            data.qvel[:] = 0
            mujoco.mj_step(model, data)
        return step

    cnn, _ = load_checkpoint(DEFAULT_CHECKPOINT)
    pipeline = GelSightPipeline.from_files()
    rays = geometry.grid_shape[0] * geometry.grid_shape[1]

    rows = [
        ("render one 320x240 image", median_ms(lambda: render(frame.height_map, frame.wrench, geometry, optics, rng)),
         10.0),
        ("CNN wrench, one image (incl. preprocessing)", median_ms(lambda: cnn.predict(image[None], reference[None])),
         10.0),
        (f"pad simulation per step, box gel ({rays} rays, wrench, points)",
         median_ms(lambda: pad.frame(data, rng)), 1.0),
        (f"pad simulation per step, taxel gel, sphere ({tdata.ncon} contacts)",
         median_ms(lambda: tpad.frame(tdata, rng)), 1.0),
        (f"pad simulation per step, taxel gel, 8x8 mm face ({fdata.ncon} contacts)",
         median_ms(lambda: fpad.frame(fdata, rng)), 1.0),
        ("contact mask from images (OpenCV)", median_ms(lambda: contact_mask(image, reference, geometry)), None),
        ("whole reading: mask, 64 points, CNN, adjustment (one prepared pair)",
         median_ms(lambda: pipeline.read(image, reference, rng)), None),
        ("mj_step of the pressed scene, box gel (for scale)", median_ms(step_pressed(model, data)), None),
        (f"mj_step of the pressed scene, taxel gel, sphere ({len(PRESS_PAD.taxel_centres())} taxels)",
         median_ms(step_pressed(tmodel, tdata)), None),
        ("mj_step of the pressed scene, taxel gel, 8x8 mm face", median_ms(step_pressed(fmodel, fdata)), None),
    ]
    print(f"GelSight Mini benchmarks, one CPU core, median of {REPEATS} runs "
          f"(pad state: {in_contact} height-map cells in contact)")
    for name, ms, target in rows:
        verdict = "" if target is None else (f"target < {target:g} ms: " + ("met" if ms < target else "MISSED"))
        print(f"  {name:<68}{ms:8.3f} ms   {verdict}")


if __name__ == "__main__":
    main()

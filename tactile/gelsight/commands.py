"""The ``tars simulate|train|evaluate gelsight`` commands: argument parsers and runners.

``policy.cli`` dispatches to these; each takes an ``argparse.Namespace`` from the matching
``add_*_arguments`` parser, shows progress and prints a summary.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path


def _command_line() -> str:
    return shlex.join(["tars", *sys.argv[1:]]) if sys.argv and sys.argv[0].endswith("tars") else shlex.join(sys.argv)


def add_simulate_arguments(parser) -> None:
    """``tars simulate gelsight --samples N --seed S [--indenters held-out] --out DIR``."""
    parser.add_argument("--samples", type=int, required=True, help="number of presses")
    parser.add_argument("--seed", type=int, required=True, help="seed of the dataset's generator")
    parser.add_argument("--indenters", choices=("train", "held-out"), default="train",
                        help="indenter family set: the training families or the held-out one")
    parser.add_argument("--out", type=Path, required=True, help="output directory")


def run_simulate(args) -> Path:
    """Generate and save a dataset; returns its directory."""
    import numpy as np

    from tactile.gelsight import dataset
    from tactile.gelsight.optics import OpticalConfig
    from tactile.sim.gelsight_pad import GelSightPadConfig

    config = dataset.DatasetConfig(samples=args.samples, seed=args.seed, indenters=args.indenters)
    pad, optics = GelSightPadConfig(), OpticalConfig()
    arrays = dataset.generate(config, pad, optics)
    out = dataset.save(args.out, arrays, config, pad, optics, command=_command_line())
    forces = np.abs(arrays["wrenches"])
    contact = arrays["masks"].mean(axis=(1, 2))
    print(f"wrote {len(forces)} presses ({config.indenters} indenters, seed {config.seed}) to {out}")
    print(f"  |F| max N: {np.round(forces[:, :3].max(0), 3).tolist()}   "
          f"|T| max N*m: {np.round(forces[:, 3:].max(0), 4).tolist()}")
    print(f"  contact area fraction: median {np.median(contact):.4f}, max {contact.max():.4f}")
    return out

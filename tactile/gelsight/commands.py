"""The ``tars simulate|train|evaluate gelsight`` commands: argument parsers and runners.

``policy.cli`` dispatches to these; each takes an ``argparse.Namespace`` from the matching
``add_*_arguments`` parser, shows progress, writes its files, prints a summary and returns
None (exit status 0); errors are raised as ``ValueError``.
"""

from __future__ import annotations

from pathlib import Path

from tactile.commands import add_config_arguments, command_line, config_from_arguments, default_checkpoint_dir
from tactile.files import portable_path, write_json_atomic


def add_simulate_arguments(parser) -> None:
    """``tars simulate gelsight --samples N --seed S [--indenters held-out] [--load-normal MIN MAX]
    [--gel box] --out DIR``; the dataset's options are `tactile.gelsight.dataset.DatasetConfig`'s
    fields, and ``--load-*`` its `LoadRanges`'."""
    from tactile.gelsight.dataset import DatasetConfig, LoadRanges

    add_config_arguments(parser, DatasetConfig)
    add_config_arguments(parser.add_argument_group("press loads"), LoadRanges, prefix="load-")
    parser.add_argument("--gel", choices=("taxels", "box"), default="taxels",
                        help="gel contact model of the pad (tactile.sim.gelsight_pad): the taxel grid "
                             "(normal force follows the indented area; the default) or the single gel box")
    parser.add_argument("--out", type=Path, required=True, help="output directory")


def run_simulate(args) -> None:
    """Generate and save a dataset in ``args.out``."""
    import numpy as np

    from dataclasses import replace

    from tactile.gelsight import dataset
    from tactile.gelsight.optics import OpticalConfig
    from tactile.sim.gelsight_press import PRESS_PAD

    from tactile.commands import check_output_folder

    loads = config_from_arguments(dataset.LoadRanges, args, prefix="load-")
    config = config_from_arguments(dataset.DatasetConfig, args, loads=loads)
    check_output_folder(args.out, dataset.DATASET_FILES)
    pad, optics = replace(PRESS_PAD, gel_model=getattr(args, "gel", "taxels")), OpticalConfig()
    arrays = dataset.generate(config, pad, optics)
    out = dataset.save(args.out, arrays, config, pad, optics, command=command_line())
    forces = np.abs(arrays["wrenches"])
    contact = arrays["masks"].mean(axis=(1, 2))
    print(f"wrote {len(forces)} presses ({config.indenters} indenters, seed {config.seed}, {pad.gel_model} gel, "
          f"normal force {loads.normal[0]:g}-{loads.normal[1]:g} N) to {out}")
    print(f"  |F| max N: {np.round(forces[:, :3].max(0), 3).tolist()}   "
          f"|T| max N*m: {np.round(forces[:, 3:].max(0), 4).tolist()}")
    print(f"  contact area fraction: median {np.median(contact):.4f}, max {contact.max():.4f}")


def add_evaluate_arguments(parser) -> None:
    """``tars evaluate gelsight --data DIR [--checkpoint FILE] [--adjustment FILE]``."""
    parser.add_argument("--data", type=Path, required=True, help="dataset written by `tars simulate gelsight`")
    parser.add_argument("--checkpoint", type=Path, default=default_checkpoint_dir() / "wrench_cnn.pt")
    parser.add_argument("--adjustment", type=Path, default=default_checkpoint_dir() / "adjustment.json")
    parser.add_argument("--force-threshold", type=float, default=0.5,
                        help="N; presses with a smaller normal force are left out of the IoU")


def run_evaluate(args) -> None:
    """Score the checkpoint, adjustment and baseline on a dataset; print the table, write DIR/metrics.json."""
    from tactile.gelsight.adjustment import load_adjustment
    from tactile.gelsight import dataset, evaluation
    from tactile.gelsight.network import load_checkpoint
    from tactile.commands import check_output_file
    from tactile.sim.gelsight_pad import GelSightPadConfig

    check_output_file(Path(args.data) / "metrics.json", "--data")
    data = dataset.load(args.data)
    model, metadata = load_checkpoint(args.checkpoint)
    adjustment = load_adjustment(args.adjustment)
    rows, columns = model.config.image_shape
    if tuple(data.images.shape[1:3]) != (rows, columns):
        raise ValueError(f"data: {args.data} holds {data.images.shape[2]}x{data.images.shape[1]} images, but the "
                         f"checkpoint {args.checkpoint} takes {columns}x{rows}")
    if "baseline_coefficients" not in metadata:
        raise ValueError(f"checkpoint: {args.checkpoint} records no baseline_coefficients (not written by "
                         "`tars train gelsight`?)")
    metrics = evaluation.evaluate(model, adjustment, metadata["baseline_coefficients"], data,
                                  GelSightPadConfig().geometry, force_threshold=args.force_threshold)
    metrics.update({"format_version": 1, "data": portable_path(args.data), "checkpoint": portable_path(args.checkpoint),
                    "adjustment": portable_path(args.adjustment), "indenters": data.meta["config"]["indenters"],
                    "seed": data.meta["config"]["seed"], "command": command_line()})
    print(evaluation.table(metrics))
    path = write_json_atomic(Path(args.data) / "metrics.json", metrics, indent=1)
    print(f"wrote {path}")

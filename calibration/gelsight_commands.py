"""``tars train gelsight``: train the wrench CNN (`tactile.gelsight.training`), then fit the
linear adjustment (`calibration.gelsight_adjustment`) on its validation predictions.

It lives in `calibration` because it uses both: `tactile` may not import `calibration`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tactile.commands import add_config_arguments, command_line, config_from_arguments, default_output_dir

TRAIN_OUTPUTS = ("wrench_cnn.pt", "adjustment.json", "training_curve.png")  # `tars train gelsight`'s set in --out


def add_train_arguments(parser) -> None:
    """``tars train gelsight --data DIR [DIR ...] [--out DIR] [--epochs E] [--seed S] ...``; the
    hyper-parameters are `tactile.gelsight.training.TrainConfig`'s fields."""
    from tactile.gelsight.training import TrainConfig

    parser.add_argument("--data", type=Path, nargs="+", required=True,
                        help="one or more datasets written by `tars simulate gelsight` with the same pad and "
                             "optics (for example training sets of different seeds), trained on together")
    parser.add_argument("--out", type=Path, default=default_output_dir("gelsight"),
                        help="output directory (default: %(default)s under the working directory; the shipped "
                             "data/gelsight is only written when given here explicitly)")
    parser.add_argument("--limit", type=int, default=None, help="use only the first N samples")
    add_config_arguments(parser.add_argument_group("training (TrainConfig)"), TrainConfig)


def run_train(args) -> None:
    """Train the wrench CNN and the baseline, fit the adjustment on the validation split, all into
    ``args.out`` as one set (checkpoint, adjustment and curve staged together and swapped in whole
    at the end: a failed, diverged or interrupted run leaves the folder as it was); print the
    validation summary."""
    from dataclasses import replace

    from calibration.gelsight_adjustment import fit_adjustment
    from tactile.commands import check_output_folder
    from tactile.files import replace_output_set
    from tactile.gelsight import dataset, training
    from tactile.gelsight.adjustment import save_adjustment

    if args.limit is not None and args.limit < 8:
        raise ValueError(f"limit: expected at least 8 samples, got {args.limit}")
    config = config_from_arguments(training.TrainConfig, args)
    out = check_output_folder(args.out, TRAIN_OUTPUTS)
    data = dataset.concatenate([dataset.load(directory) for directory in args.data])
    if args.limit is not None:
        data = replace(data, **{name: getattr(data, name)[:args.limit] for name in dataset.ARRAYS},
                       families=data.families[:args.limit])
    training.check_training_data(data, config)
    with replace_output_set(out, TRAIN_OUTPUTS) as staging:
        summary = training.train(data, config, staging, command=command_line())
        predictions, labels = summary["validation_predictions"], summary["validation_labels"]
        adjustment = fit_adjustment(predictions, labels)
        save_adjustment(staging / "adjustment.json", adjustment,
                        {"fitted_on": "validation split of the training data", "samples": len(labels),
                         "command": command_line()})
    print(f"trained {summary['parameters']} parameters on {len(data)} samples for {config.epochs} epochs; "
          f"final validation loss {summary['history'][-1]['val_loss']:.4f}")
    rmse = np.sqrt(np.mean((adjustment.apply(predictions) - labels) ** 2, axis=0))
    print("validation RMSE (adjusted) [Fx Fy Fz N, Tx Ty Tz N*m]:", " ".join(f"{v:.4f}" for v in rmse))
    print(f"wrote {out / 'wrench_cnn.pt'}, {out / 'adjustment.json'}, {out / 'training_curve.png'}")

"""``tars train gelsight``: train the wrench CNN (`tactile.gelsight.training`), then fit the
linear adjustment (`calibration.gelsight_adjustment`) on its validation predictions.

It lives in `calibration` because it uses both: `tactile` may not import `calibration`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tactile.commands import add_config_arguments, command_line, config_from_arguments, default_checkpoint_dir


def add_train_arguments(parser) -> None:
    """``tars train gelsight --data DIR [DIR ...] [--out DIR] [--epochs E] [--seed S] ...``; the
    hyper-parameters are `tactile.gelsight.training.TrainConfig`'s fields."""
    from tactile.gelsight.training import TrainConfig

    parser.add_argument("--data", type=Path, nargs="+", required=True,
                        help="one or more datasets written by `tars simulate gelsight` with the same pad and "
                             "optics (for example training sets of different seeds), trained on together")
    parser.add_argument("--out", type=Path, default=default_checkpoint_dir(), help="output directory")
    parser.add_argument("--limit", type=int, default=None, help="use only the first N samples")
    add_config_arguments(parser.add_argument_group("training (TrainConfig)"), TrainConfig)


def run_train(args) -> None:
    """Train the wrench CNN and the baseline, fit the adjustment on the validation split, all into
    ``args.out``; print the validation summary."""
    from dataclasses import replace

    from calibration.gelsight_adjustment import fit_adjustment
    from tactile.gelsight import dataset, training
    from tactile.gelsight.adjustment import save_adjustment

    data = dataset.concatenate([dataset.load(directory) for directory in args.data])
    if args.limit is not None:
        if args.limit < 8:
            raise ValueError(f"limit: expected at least 8 samples, got {args.limit}")
        data = replace(data, **{name: getattr(data, name)[:args.limit] for name in dataset.ARRAYS},
                       families=data.families[:args.limit])
    config = config_from_arguments(training.TrainConfig, args)
    summary = training.train(data, config, args.out, command=command_line())
    print(f"trained {summary['parameters']} parameters on {len(data)} samples for {config.epochs} epochs; "
          f"final validation loss {summary['history'][-1]['val_loss']:.4f}")
    predictions, labels = summary["validation_predictions"], summary["validation_labels"]
    adjustment = fit_adjustment(predictions, labels)
    adjustment_path = save_adjustment(Path(args.out) / "adjustment.json", adjustment,
                                      {"fitted_on": "validation split of the training data",
                                       "samples": len(labels), "command": command_line()})
    rmse = np.sqrt(np.mean((adjustment.apply(predictions) - labels) ** 2, axis=0))
    print("validation RMSE (adjusted) [Fx Fy Fz N, Tx Ty Tz N*m]:", " ".join(f"{v:.4f}" for v in rmse))
    print(f"wrote {summary['checkpoint']}, {adjustment_path}, {summary['curve']}")

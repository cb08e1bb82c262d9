"""Calibration files on the ten held-out simulated presses, pooled as ``tars demo`` pools them.

Run: ``.venv/bin/python bench/bubble_held_out.py [--calibration FILE ...]`` (about half a minute a
file on one core; default: the shipped pre-stressed, force-scaled, equilibrium-reference and
support-refit files).

``tars demo`` calibrates its own files; this scores files already made (the shipped ones, or any
``tars calibrate`` output for the simulated bubble) on the same presses: the ten shipped
``data/recordings/sim-*`` presses no calibration was fitted on (`calibration.bubble_estimates.simulated_split`),
streamed through the RGB-D front end (`estimate_recording`), their net-force errors pooled and split
along each frame's estimated contact normal (`pooled_errors`). Printed per file: normal and shear
RMSE in N and as % of their peaks (the issue's 5% / 10% targets), the force-vector RMSE and the
magnitude gain (slope of estimated on true |F| through the origin, all valid frames). ``--plot
PATH`` also draws estimated against true |F| over every held-out frame, one panel per file
(`docs/soft-bubble.md` shows ``--plot data/results/bubble-held-out.png``).
"""

import argparse
import sys
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bubble_fresh_presses import GAIN_RANGE  # noqa: E402  (drawn as the fresh-press target's bounds)
from bubble_fresh_presses import gain as magnitude_gain  # noqa: E402

DEFAULT_FILES = ("sim-bubble-prestressed-scaled.json", "sim-bubble-equilibrium.json", "sim-bubble-refit.json")


def net_forces(tables, directories) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Over the valid frames of `EstimateTable`s of the recordings ``directories``: true net forces
    (n, 3) N, estimated ones (n, 3) N, and each frame's indenter (``sim-box_edge-1`` gives ``box_edge``)."""
    truth, estimated, kinds = [], [], []
    for table, directory in zip(tables, directories):
        valid = table.valid
        truth.append(table.truth[valid])
        estimated.append(table.wrench[valid, :3])
        kinds += [directory.name.removeprefix("sim-").rsplit("-", 1)[0]] * int(valid.sum())
    return np.concatenate(truth), np.concatenate(estimated), kinds


def plot(panels: dict, path: Path) -> None:
    """One panel per calibration file: estimated against true |F|, coloured by indenter, with the
    identity and the fresh-press target's gain lines. ``panels`` {file name: (true |F| (n,) N,
    estimated |F| (n,) N, kinds, gain)}."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, len(panels), figsize=(3.8 * len(panels), 3.9), sharex=True, sharey=True,
                                squeeze=False)
    top = 1.1 * max(max(truth.max(), estimated.max()) for truth, estimated, _, _ in panels.values())
    for axis, (name, (truth, estimated, kinds, gain)) in zip(axes[0], panels.items()):
        for kind in dict.fromkeys(kinds):
            rows = np.array([k == kind for k in kinds])
            axis.scatter(truth[rows], estimated[rows], s=8, label=kind)
        axis.plot([0, top], [0, top], "k-", lw=0.8)
        for bound in GAIN_RANGE:
            axis.plot([0, top], [0, bound * top], "k:", lw=0.6)
        axis.set_title(f"{name}\ngain {gain:.2f}, {len(truth)} frames", fontsize=8)
        axis.set_xlabel("true |F| (N)")
        axis.legend(fontsize=7, loc="upper left")
    axes[0][0].set_ylabel("estimated |F| (N)")
    axes[0][0].set_xlim(0, top)
    axes[0][0].set_ylim(0, top)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(path.stem + ".partial.png")
    figure.savefig(temporary, dpi=120)
    plt.close(figure)
    temporary.replace(path)


def main() -> None:
    from calibration.bubble import Calibration
    from calibration.bubble_estimates import estimate_recording, pooled_errors, simulated_split
    from tactile.bubble import load_sensor, open_recording

    data = ROOT / "data"
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calibration", type=Path, nargs="+",
                        default=[data / "calibrations" / name for name in DEFAULT_FILES], metavar="FILE")
    parser.add_argument("--plot", type=Path, default=None, help="also draw estimated against true |F| there (PNG)")
    args = parser.parse_args()
    description = load_sensor(data / "sensors" / "sim-bubble.json")
    held_out = simulated_split(data / "recordings")[1]
    print(common.machine_line())
    print(f"{len(held_out)} held-out presses; normal / shear RMSE (% of peak), force-vector RMSE, |F| gain")
    panels = {}
    for path in args.calibration:
        calibration = Calibration.load(path)
        tables = [estimate_recording(open_recording(d), description, calibration, progress=False) for d in held_out]
        errors = pooled_errors(tables)
        normal = 100 * errors["normal_rmse_n"] / errors["peak_normal_n"]
        shear = 100 * errors["shear_rmse_n"] / errors["peak_shear_n"]
        truth, estimated, kinds = net_forces(tables, held_out)
        gain = magnitude_gain(estimated, truth)
        panels[path.name] = (np.linalg.norm(truth, axis=1), np.linalg.norm(estimated, axis=1), kinds, gain)
        print(f"{path.name:>38}: normal {errors['normal_rmse_n']:.3f} N ({normal:.1f}%), shear "
              f"{errors['shear_rmse_n']:.3f} N ({shear:.1f}%), vector {errors['vector_rmse_n']:.3f} N, "
              f"gain {gain:.2f}", flush=True)
    if args.plot is not None:
        plot(panels, args.plot)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()

"""Calibration files on the ten held-out simulated presses, pooled as ``tars demo`` pools them.

Run: ``.venv/bin/python bench/bubble_held_out.py [--calibration FILE ...]`` (about half a minute a
file on one core; default: the shipped pre-stressed, force-scaled, equilibrium-reference and
support-refit files).

``tars demo`` calibrates its own files; this scores files already made (the shipped ones, or any
``tars calibrate`` output for the simulated bubble) on the same presses: the ten shipped
``data/recordings/sim-*`` presses no calibration was fitted on (`calibration.bubble_estimates.simulated_split`),
streamed through the RGB-D front end (`estimate_recording`), their net-force errors pooled and split
along each frame's estimated contact normal (`pooled_errors`). Printed per file: normal and shear
RMSE in N and as % of their peaks (the issue's 5% / 10% targets), and the force-vector RMSE.
"""

import argparse
import sys
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DEFAULT_FILES = ("sim-bubble-prestressed-scaled.json", "sim-bubble-equilibrium.json", "sim-bubble-refit.json")


def main() -> None:
    from calibration.bubble import Calibration
    from calibration.bubble_estimates import estimate_recording, pooled_errors, simulated_split
    from tactile.bubble import load_sensor, open_recording

    data = ROOT / "data"
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calibration", type=Path, nargs="+",
                        default=[data / "calibrations" / name for name in DEFAULT_FILES], metavar="FILE")
    args = parser.parse_args()
    description = load_sensor(data / "sensors" / "sim-bubble.json")
    held_out = simulated_split(data / "recordings")[1]
    print(common.machine_line())
    print(f"{len(held_out)} held-out presses; normal / shear RMSE (% of peak), force-vector RMSE")
    for path in args.calibration:
        calibration = Calibration.load(path)
        tables = [estimate_recording(open_recording(d), description, calibration, progress=False) for d in held_out]
        errors = pooled_errors(tables)
        normal = 100 * errors["normal_rmse_n"] / errors["peak_normal_n"]
        shear = 100 * errors["shear_rmse_n"] / errors["peak_shear_n"]
        print(f"{path.name:>38}: normal {errors['normal_rmse_n']:.3f} N ({normal:.1f}%), shear "
              f"{errors['shear_rmse_n']:.3f} N ({shear:.1f}%), vector {errors['vector_rmse_n']:.3f} N", flush=True)


if __name__ == "__main__":
    main()

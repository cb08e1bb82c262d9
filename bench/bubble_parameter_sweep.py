"""How the simulated bubble's held-out errors depend on the three calibrated parameters.

Run: ``.venv/bin/python bench/bubble_parameter_sweep.py`` (about 5 minutes on two cores; the
shipped ``data/recordings/sim-*``).

``tars demo`` calibrates on 20 frames of the first press of each indenter and scores the ten
other presses through the RGB-D front end. This script scores those same ten presses, the
same way, for a grid of parameters instead of the calibrated ones: membrane stiffness E*t,
and the sparsity as its scale ``lambda * E*t`` (m; the calibration searches this scale), at
Poisson ratio 0.5 (in a scratch sweep at the 10 mm scale it beat 0.3 and 0.4 at every
stiffness from 600 to 1100 N/m). The shipped
calibration is scored first. The table shows how far the parameters a 20-frame calibration
finds are from the best the pipeline could do with these presses, and which way the normal
and the shear errors pull.

Errors: RMSE of the net force split along the contact normal, as % of the peak normal or
shear force over the frames (as ``tars demo`` prints them).
"""

import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from calibration.bubble import Calibration  # noqa: E402
from calibration.bubble_estimates import estimate_recording  # noqa: E402
from calibration.demo import INDENTERS  # noqa: E402
from calibration.errors import error_table  # noqa: E402
from tactile.bubble import load_sensor, open_recording  # noqa: E402

DATA = ROOT / "data"
STIFFNESSES = (600.0, 800.0, 1000.0, 1200.0)  # N/m
SPARSITY_SCALES = (0.01, 0.02, 0.03, 0.05)  # m, lambda * E*t
POISSON = 0.5
WORKERS = 2


def held_out_recordings() -> list:
    """The presses ``tars demo`` does not calibrate on (all but ``sim-<indenter>-0``)."""
    fitting = {f"sim-{name}-0" for name in INDENTERS}
    return sorted(p for p in (DATA / "recordings").glob("sim-*") if p.is_dir() and p.name not in fitting)


def score(parameters: tuple) -> tuple:
    """(normal %, shear %) of the held-out presses for (E*t N/m, Poisson, lambda m^2/N)."""
    stiffness, poisson, sparsity = parameters
    description = load_sensor(DATA / "sensors" / "sim-bubble.json")
    calibration = replace(Calibration.load(DATA / "calibrations" / "sim-bubble.json"),
                          stiffness=stiffness, poisson=poisson, sparsity=sparsity)
    estimated, truth, normals = [], [], []
    for directory in held_out_recordings():
        table = estimate_recording(open_recording(directory), description, calibration, progress=False)
        estimated.append(table.wrench[:, :3])
        truth.append(table.truth)
        normals.append(table.contact_normal)
    errors = error_table(np.concatenate(estimated), np.concatenate(truth), normals=np.concatenate(normals))
    return (100.0 * errors["normal_rmse_n"] / errors["peak_normal_n"],
            100.0 * errors["shear_rmse_n"] / errors["peak_shear_n"])


def main():
    print(common.machine_line())
    shipped = Calibration.load(DATA / "calibrations" / "sim-bubble.json")
    grid = [(e, POISSON, scale / e) for e in STIFFNESSES for scale in SPARSITY_SCALES]
    points = [(shipped.stiffness, shipped.poisson, shipped.sparsity)] + grid
    with ProcessPoolExecutor(WORKERS) as pool:
        results = list(pool.map(score, points))
    normal, shear = results[0]
    print(f"{len(held_out_recordings())} held-out presses, RGB-D front end; normal / shear RMSE as % of peak")
    print(f"shipped calibration (E*t {shipped.stiffness:.0f} N/m, Poisson {shipped.poisson:.2f}, "
          f"scale {shipped.sparsity * shipped.stiffness * 1e3:.0f} mm): {normal:.1f}% / {shear:.1f}%")
    print("grid at Poisson 0.5, rows E*t (N/m), columns sparsity scale lambda * E*t (mm):")
    print("E*t    " + "".join(f"{scale * 1e3:>14.0f}" for scale in SPARSITY_SCALES))
    for i, stiffness in enumerate(STIFFNESSES):
        cells = results[1 + i * len(SPARSITY_SCALES):1 + (i + 1) * len(SPARSITY_SCALES)]
        print(f"{stiffness:6.0f} " + "".join(f"{n:6.1f} / {s:5.1f}" for n, s in cells))
    best = min(range(len(grid)), key=lambda k: max(results[1 + k][0] / 5.0, results[1 + k][1] / 10.0))
    e, _, lam = grid[best]
    print(f"closest to the 5% / 10% targets: E*t {e:.0f} N/m, scale {lam * e * 1e3:.0f} mm: "
          f"{results[1 + best][0]:.1f}% / {results[1 + best][1]:.1f}%")


if __name__ == "__main__":
    main()

"""How the simulated bubble's held-out errors depend on the three calibrated parameters.

Run: ``.venv/bin/python bench/bubble_parameter_sweep.py`` (about 11 minutes on two cores;
the shipped ``data/recordings/sim-*``), or with ``--model-only`` (about 2 minutes).

``tars demo`` calibrates on 20 frames of the first press of each indenter and scores the ten
other presses through the RGB-D front end. This script scores those same ten presses, the
same way, for a grid of parameters instead of the calibrated ones: membrane stiffness E*t,
and the sparsity as its scale ``lambda * E*t`` (m; the calibration searches this scale), at
Poisson ratio 0.5 (it beat 0.3 and 0.4 at every stiffness from 600 to 1100 N/m at the 10 mm
scale, and 0.4 at the grid's best points). The shipped calibration is scored first.

``--model-only`` feeds the FEM the simulator's own displacements and pressure on the
simulator's mesh instead (the demo's "no camera" row), over a wider grid that includes the
Poisson ratio and the direct estimate (scale 0): the best these presses allow the linear
membrane model with perfect displacements. Both grids choose parameters on the held-out
presses themselves, so their best points are optimistic bounds, not what a calibration
can expect.

Errors: RMSE of the net force split along the contact normal, as % of the peak normal or
shear force over the frames (as ``tars demo`` prints them).
"""

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from calibration.bubble import Calibration  # noqa: E402
from calibration.bubble_estimates import (estimate_recording, model_only_errors, pooled_errors,  # noqa: E402
                                          simulated_split)
from tactile.bubble import load_sensor, open_recording  # noqa: E402

DATA = ROOT / "data"
CAMERA_GRID = {"poisson": (0.5,), "stiffness": (350.0, 450.0, 600.0, 800.0, 1000.0, 1200.0),  # N/m
               "scale": (0.003, 0.005, 0.01, 0.02, 0.03, 0.05)}  # m, lambda * E*t
MODEL_GRID = {"poisson": (0.3, 0.4, 0.5), "stiffness": (500.0, 700.0, 900.0, 1100.0, 1400.0, 1800.0),
              "scale": (0.0, 0.001, 0.003, 0.01, 0.03, 0.1)}
WORKERS = 2


def held_out_recordings() -> list:
    """The presses ``tars demo`` does not calibrate on."""
    return simulated_split(DATA / "recordings")[1]


def _percentages(errors: dict) -> tuple:
    return (100.0 * errors["normal_rmse_n"] / errors["peak_normal_n"],
            100.0 * errors["shear_rmse_n"] / errors["peak_shear_n"])


def _calibration(stiffness: float, poisson: float, scale: float) -> Calibration:
    shipped = Calibration.load(DATA / "calibrations" / "sim-bubble.json")
    return replace(shipped, stiffness=stiffness, poisson=poisson, sparsity=scale / stiffness)


def score_camera(parameters: tuple) -> tuple:
    """(normal %, shear %) of the held-out presses through the RGB-D front end, for
    (E*t N/m, Poisson, scale m)."""
    description = load_sensor(DATA / "sensors" / "sim-bubble.json")
    calibration = _calibration(*parameters)
    return _percentages(pooled_errors([estimate_recording(open_recording(directory), description, calibration,
                                                          progress=False) for directory in held_out_recordings()]))


def score_model_only(parameters: tuple) -> tuple:
    """(normal %, shear %) of the held-out presses from the simulator's own displacements."""
    return _percentages(model_only_errors(held_out_recordings(), _calibration(*parameters)))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model-only", action="store_true",
                        help="the simulator's displacements instead of the RGB-D front end")
    args = parser.parse_args()
    grid, score = (MODEL_GRID, score_model_only) if args.model_only else (CAMERA_GRID, score_camera)
    print(common.machine_line())
    shipped = Calibration.load(DATA / "calibrations" / "sim-bubble.json")
    points = [(e, nu, scale) for nu in grid["poisson"] for e in grid["stiffness"] for scale in grid["scale"]]
    shipped_point = (shipped.stiffness, shipped.poisson, shipped.sparsity * shipped.stiffness)
    with ProcessPoolExecutor(WORKERS) as pool:
        results = list(pool.map(score, [shipped_point] + points))
    source = "the simulator's displacements" if args.model_only else "RGB-D front end"
    print(f"{len(held_out_recordings())} held-out presses, {source}; normal / shear RMSE as % of peak")
    print(f"shipped calibration (E*t {shipped.stiffness:.0f} N/m, Poisson {shipped.poisson:.2f}, "
          f"scale {shipped_point[2] * 1e3:.0f} mm): {results[0][0]:.1f}% / {results[0][1]:.1f}%")
    cells = dict(zip(points, results[1:]))
    for nu in grid["poisson"]:
        print(f"Poisson {nu}: rows E*t (N/m), columns sparsity scale lambda * E*t (mm):")
        print("E*t    " + "".join(f"{scale * 1e3:>14.0f}" for scale in grid["scale"]))
        for e in grid["stiffness"]:
            print(f"{e:6.0f} " + "".join(f"{cells[(e, nu, s)][0]:6.1f} / {cells[(e, nu, s)][1]:5.1f}"
                                         for s in grid["scale"]))
    least = min(points, key=lambda p: cells[p][0])
    closest = min(points, key=lambda p: max(cells[p][0] / 5.0, cells[p][1] / 10.0))
    for label, (e, nu, scale) in (("least normal error", least), ("closest to the 5% / 10% targets", closest)):
        print(f"{label}: E*t {e:.0f} N/m, Poisson {nu}, scale {scale * 1e3:.0f} mm: "
              f"{cells[(e, nu, scale)][0]:.1f}% / {cells[(e, nu, scale)][1]:.1f}%")


if __name__ == "__main__":
    main()

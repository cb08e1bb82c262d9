"""The nonlinear membrane and the refit through the RGB-D front end, on the simulated presses.

Run: ``.venv/bin/python bench/bubble_nonlinear_camera.py`` (about 5 minutes on one core; the
shipped ``data/recordings/sim-*`` and ``data/calibrations/sim-bubble.json``).

The front end (flow, depth lifting, zero-force fill) runs once per frame with the shipped
calibration's settings; only the FEM estimate is repeated. For each estimator, E*t and the
sparsity scale ``lambda * E*t`` are chosen on every frame of the five presses ``tars demo``
calibrates on (least vector RMSE of the net force over a grid, Poisson ratio 0.5), and the
ten held-out presses are scored with them: RMSE of the net force split along the estimated
contact normal, % of the peak normal or shear force (as ``tars demo`` prints them). Both
models are given the same grid, so the comparison is fair to each; ``tars demo``'s own
calibration (4 frames a press, a golden-section refinement) differs in detail.

Estimators: the linear membrane and the nonlinear one (`fem.nonlinear`, reference taken as
stress-free, its sparse estimate's higher-order forces at a first linearised estimate), each
group-sparse alone and with the refit of `fem.debias`.
"""

import itertools
import sys
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from calibration.bubble import Calibration  # noqa: E402
from calibration.bubble_estimates import simulated_split  # noqa: E402
from calibration.errors import error_table  # noqa: E402
from fem import BubbleModel  # noqa: E402
from tactile.bubble import load_sensor, open_recording  # noqa: E402
from tactile.bubble.sensor import BubbleSensor  # noqa: E402

DATA = ROOT / "data"
STIFFNESS_GRID = tuple(np.geomspace(500.0, 1600.0, 11))  # N/m
SCALE_GRID = (0.003, 0.01, 0.03)  # m, lambda * E*t
POISSON = 0.5
ESTIMATORS = (("linear", False), ("linear", True), ("nonlinear", False), ("nonlinear", True))


def observe(directory, description, shipped):
    """The front end's observations of one recording: (sensor, [(observation | None, dp Pa)], truth (F, 3) N)."""
    recording = open_recording(directory)
    sensor = BubbleSensor.from_recording(recording, description, shipped.reference_rows(recording),
                                         stiffness=shipped.stiffness, poisson=shipped.poisson,
                                         sparsity=shipped.sparsity, config=shipped.front_end_config())
    pressures = description.pressure_pa(recording.column(description.pressure_column))
    frames = []
    for row, frame in enumerate(recording.frames):
        delta_p = sensor.delta_p(float(pressures[row]))
        observation = sensor.observe(recording.color(frame), recording.depth(frame, description.depth_unit_m))
        frames.append((observation if observation.quality.valid else None, delta_p))
    mount = description.force_torque
    truth = mount.forces_in_sensor(np.column_stack([recording.column(c) for c in mount.columns[:3]]))
    return sensor, frames, truth


def score(presses, membrane: str, debias: bool, stiffness: float, scale: float) -> dict:
    """`error_table` of the net force over the valid frames of ``presses``, warm-started per press."""
    estimated, truth, normals = [], [], []
    for sensor, frames, forces in presses:
        reference = sensor.model
        model = BubbleModel(reference.vertices, reference.triangles, reference.rim, stiffness, POISSON,
                            membrane=membrane)
        fill_sensor = sensor.with_parameters(stiffness, POISSON)  # the zero-force fill of this E*t
        previous = None
        for (observation, delta_p), force in zip(frames, forces):
            if observation is None:
                continue
            U = fill_sensor.displacements(observation, delta_p)
            previous = model.estimate(U, delta_p, sparsity=scale / stiffness, initial=previous)
            estimate = model.estimate(U, delta_p, sparsity=scale / stiffness, initial=previous, debias="support+ring") \
                if debias else previous
            estimated.append(estimate.net_force)
            truth.append(force)
            normals.append(estimate.contact_normal)
    return error_table(np.array(estimated), np.array(truth), normals=np.array(normals))


def percentages(table: dict) -> tuple[float, float]:
    return (100.0 * table["normal_rmse_n"] / table["peak_normal_n"],
            100.0 * table["shear_rmse_n"] / table["peak_shear_n"])


def main() -> int:
    shipped = Calibration.load(DATA / "calibrations" / "sim-bubble.json")
    description = shipped.sensor_description(load_sensor(DATA / "sensors" / "sim-bubble.json"))
    fitting, held_out = simulated_split(DATA / "recordings")
    fit_presses = [observe(d, description, shipped) for d in fitting]
    test_presses = [observe(d, description, shipped) for d in held_out]
    print(f"{len(fitting)} fitting presses, {len(held_out)} held-out; grid E*t "
          f"{STIFFNESS_GRID[0]:.0f}-{STIFFNESS_GRID[-1]:.0f} N/m ({len(STIFFNESS_GRID)}), scale "
          f"{', '.join(f'{1000 * s:g}' for s in SCALE_GRID)} mm, Poisson {POISSON}")
    print(f"{'estimator':>28s} | {'E*t N/m':>7s} {'scale mm':>8s} | fit vector RMSE N | held-out normal % / shear %")
    for membrane, debias in ESTIMATORS:
        loss, stiffness, scale = min((score(fit_presses, membrane, debias, s, c)["vector_rmse_n"], s, c)
                                     for s, c in itertools.product(STIFFNESS_GRID, SCALE_GRID))
        normal, shear = percentages(score(test_presses, membrane, debias, stiffness, scale))
        name = f"{membrane}, {'group-sparse + refit' if debias else 'group-sparse'}"
        print(f"{name:>28s} | {stiffness:7.0f} {1000 * scale:8.0f} | {loss:17.3f} | {normal:6.1f} / {shear:5.1f}",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The membrane models' own floor: calibrated on the simulator's exact displacements, tested on
other presses' exact displacements.

Run: ``.venv/bin/python bench/bubble_exact_calibration.py [--fresh-seed 2029] [--models ...]`` (the
shipped ``data/recordings/sim-*``; about 35 minutes on one core with the default grids, 25 of them
the rest-height search, 3-4 the inflated rest shape; ``--models`` picks the rows).

The demo's calibration is fitted to what the RGB-D front end measures, so its E*t and sparsity
absorb the front end's errors; fed exact displacements it is not at its best (the README's
"simulator's own displacements" rows). Here the same search (`calibration.bubble.fit_membrane`:
E*t, Poisson ratio, sparsity, and the nonlinear model's rest shape) runs on the same 20 frames
of the five calibration presses (`calibration.demo.CALIBRATION_ROWS`), but with the simulator's
own vertex displacements and pressure as the observation and its net contact force as the
truth, on its own mesh. The fitted models then estimate every frame of the ten held-out presses
from their exact displacements (`calibration.bubble_estimates.model_only_errors`, warm-started
frame to frame). What is left is the model's error (the membrane law, the lumped pressure,
MuJoCo's flex discretisation, the dynamics of the presses), with no camera in it: the
issue's "from the simulator's exact displacements" target (normal <= 3% of peak).

Rows: the linear model; the nonlinear one with the reference unstressed; with the calibrated
rest shape (`fem.geometry.lowered_dome`, searched); and, as the bound of what a rest shape can
do, with the simulator's own stress-free shape (``rest_vertices``) and its reference gauge
pressure, E*t, Poisson ratio and sparsity fitted the same way. A real bubble's stress-free
shape is not known; that row says how much the lowered dome leaves on the table. Between them,
the rest shape that the reference gauge pressure inflates to the reference at each E*t and
Poisson ratio tried (`fem.rest_shape`, ``inflated_rest``): no shape searched, the physics'. The last
row fits nothing: the simulator's rest shape at its own E*t and Poisson ratio, the direct estimate
(sparsity 0).

The grids are finer than the camera calibration's (E*t on 21 log-spaced points instead of 6,
Poisson ratio in steps of 0.05, rest height in steps of 0.005): exact data can resolve them, and
the calibration's greedy search (Poisson ratio chosen on the direct estimate at the grid's E*t,
then the sparsity, then E*t refined) lands far from the best parameters on the coarse grid
(``--stiffness-steps 6`` shows it). ``--fresh-seed S ...`` also tests every fitted model on
one fresh press per indenter of each seed (`bubble_fresh_presses.fresh_recordings`, the same
folders as that bench's, ``out/bench/fresh-presses/seed-S``, simulated when missing), presses
the fit never sees. The fitted
calibrations are written to ``out/bench/exact-calibration/``.
"""

import argparse
import sys
import time
from functools import partial
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bubble_fresh_presses import fresh_recordings  # noqa: E402

from calibration.bubble import Calibration, CalibrationConfig, MeasuredFrames, fit_membrane, fit_parameters  # noqa: E402
from calibration.bubble_estimates import model_only_errors, simulated_split  # noqa: E402
from calibration.commands import parse_rows  # noqa: E402
from calibration.demo import CALIBRATION_ROWS  # noqa: E402
from fem import BubbleModel  # noqa: E402
from tactile.bubble import load_sensor  # noqa: E402
from tactile.bubble.description import ForceTorqueMount  # noqa: E402
from tactile.bubble.lifting import Observation  # noqa: E402
from tactile.sim.bubble_recording import read_ground_truth  # noqa: E402

REST_HEIGHT_RATIOS = tuple(np.round(np.arange(1.0, 0.9499, -0.005), 3))  # the rest shapes searched
POISSON_GRID = (0.3, 0.35, 0.4, 0.45, 0.5)
STIFFNESS_STEPS = 21  # E*t from 200 to 20,000 N/m in steps of 26% (the calibration's default 6: 2.5x)
REST_SHAPES = {"nonlinear-inflated-rest": "inflated", "nonlinear-simulator-rest": "simulator"}
MODELS = ("linear", "nonlinear", "nonlinear-prestressed", "nonlinear-inflated-rest", "nonlinear-simulator-rest",
          "simulator-own")


def exact_frames(directory: Path, rows, rest_shape: str | None = None) -> MeasuredFrames:
    """The calibration rows of one simulated press, observed exactly: every non-rim vertex's true
    displacement, the true pressure change, the true net contact force (mesh frame); the model
    is the linear one, or with ``rest_shape`` "simulator" `simulator_rest_model`, with "inflated"
    `inflated_rest_model`."""
    ground = read_ground_truth(directory)
    if rest_shape is None:
        model = BubbleModel(ground.reference_vertices, ground.triangles, ground.rim)
    else:
        model = {"simulator": simulator_rest_model, "inflated": inflated_rest_model}[rest_shape](ground)
    observed = np.ones(len(ground.reference_vertices), dtype=bool)
    observed[ground.rim] = False
    observations = [Observation(displacements=np.where(observed[:, None], ground.displacements[k], 0.0),
                                observed=observed) for k in rows]
    delta_p = ground.pressure_pa[rows] - ground.reference_pressure_pa
    return MeasuredFrames(model, observations, np.asarray(delta_p, dtype=np.float64), ground.net_wrench[rows, :3])


def simulator_rest_model(ground, stiffness: float = 800.0, poisson: float = 0.3) -> BubbleModel:
    """The nonlinear model of a recording measured from the simulator's stress-free shape, its
    reference pre-stressed by the inflation at the reference gauge pressure."""
    return BubbleModel(ground.reference_vertices, ground.triangles, ground.rim, stiffness=stiffness, poisson=poisson,
                       membrane="nonlinear", rest_vertices=ground.rest_vertices, reference_gauge=reference_gauge(ground))


def inflated_rest_model(ground, stiffness: float = 800.0, poisson: float = 0.3) -> BubbleModel:
    """The nonlinear model of a recording pre-stressed from the rest shape that its reference gauge
    pressure inflates to its reference at these E*t and Poisson ratio (`fem.rest_shape`): what the
    physics says of a rest shape nobody measured."""
    return BubbleModel(ground.reference_vertices, ground.triangles, ground.rim, stiffness=stiffness, poisson=poisson,
                       membrane="nonlinear", reference_gauge=reference_gauge(ground), inflated_rest=True)


def reference_gauge(ground) -> float:
    """Pa, a recording's reference gauge pressure (its absolute reference pressure less the ambient)."""
    return ground.reference_pressure_pa - ground.parameters["config"]["atmospheric"]


def percent_of_peak(errors: dict) -> tuple[float, float]:
    """Normal and shear RMSE of an `error_table` as % of their peaks."""
    return (100 * errors["normal_rmse_n"] / errors["peak_normal_n"], 100 * errors["shear_rmse_n"] / errors["peak_shear_n"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT / "data", help="the shipped data folder")
    parser.add_argument("--rest-height-ratios", type=float, nargs="+", default=REST_HEIGHT_RATIOS,
                        help="the nonlinear model's rest shapes searched (default: 1 to 0.95 in steps of 0.005)")
    parser.add_argument("--poisson-grid", type=float, nargs="+", default=POISSON_GRID, help="Poisson ratios searched")
    parser.add_argument("--fresh-seed", type=int, nargs="+", default=[],
                        help="also test on one fresh press per indenter of each of these seeds (the shipped "
                             "presses: 0)")
    parser.add_argument("--stiffness-steps", type=int, default=STIFFNESS_STEPS,
                        help=f"points of the log-spaced E*t grid (default {STIFFNESS_STEPS}; the calibration's: "
                             f"{CalibrationConfig.stiffness_steps})")
    parser.add_argument("--models", nargs="+", choices=MODELS, default=MODELS, help="rows to fit (default: all)")
    args = parser.parse_args()
    fresh = {seed: fresh_recordings(ROOT / "out" / "bench" / "fresh-presses" / f"seed-{seed}", seed)
             for seed in args.fresh_seed}
    saved = ROOT / "out" / "bench" / "exact-calibration"

    fitting, held_out = simulated_split(args.data / "recordings")
    rows = [parse_rows(CALIBRATION_ROWS, len(read_ground_truth(d).t_s)) for d in fitting]
    columns = load_sensor(args.data / "sensors" / "sim-bubble.json").force_torque.columns
    truth_frame = ForceTorqueMount(columns=columns, rotation=np.eye(3), force_bias=np.zeros(3),
                                   torque_bias=np.zeros(3), calibrate=False)  # the truth is in the mesh frame
    print(common.machine_line())
    print(f"calibrating on the exact displacements of {sum(len(r) for r in rows)} frames of {len(fitting)} presses, "
          f"testing on {len(held_out)} held-out presses" + "".join(f", {len(d)} fresh ones of seed {seed}"
                                                                    for seed, d in fresh.items()))
    print(f"{'membrane':<40} {'E*t N/m':>8} {'Poisson':>7} {'lambda*E mm':>11} {'loss N^2':>9} "
          f"{'normal %':>8} {'shear %':>7} {'vector N':>8} {'fit s':>6}"
          + "".join(f" {f'{seed} normal / shear %':>22}" for seed in fresh))
    ratios = tuple(args.rest_height_ratios)
    searches = [("linear", "linear", (1.0,)), ("nonlinear", "nonlinear", (1.0,)),
                ("nonlinear-prestressed", "nonlinear", ratios), ("nonlinear-inflated-rest", "nonlinear", None),
                ("nonlinear-simulator-rest", "nonlinear", None),
                ("simulator-own", "nonlinear", None)]
    plain = [exact_frames(d, r) for d, r in zip(fitting, rows)]
    for name, membrane, searched in (search for search in searches if search[0] in args.models):
        config = CalibrationConfig(membrane=membrane, rest_height_ratios=searched or (1.0,),
                                   poisson_grid=tuple(args.poisson_grid), stiffness_steps=args.stiffness_steps)
        start = time.perf_counter()
        if name == "simulator-own":
            simulator = read_ground_truth(fitting[0]).parameters["config"]
            ratio, fit = None, (simulator["young"] * simulator["thickness"], simulator["poisson"], 0.0, float("nan"))
        elif searched is None:
            measured = [exact_frames(d, r, rest_shape=REST_SHAPES[name]) for d, r in zip(fitting, rows)]
            ratio, fit = None, fit_parameters(measured, truth_frame, config, membrane=membrane)
        else:
            _, ratio, fit, _ = fit_membrane(plain, truth_frame, config)
        seconds = time.perf_counter() - start
        stiffness, poisson, scale, loss = fit[:4]
        calibration = Calibration(sensor="sim-bubble", stiffness=float(stiffness), poisson=float(poisson),
                                  sparsity=float(scale / stiffness), mount=truth_frame, mount_fitted=False,
                                  config=config, front_end={}, data=[], membrane=membrane,
                                  rest_height_ratio=ratio if searched and searched != (1.0,) else None)
        calibration.save(saved / f"{name}.json")
        # the simulator's rest shape (fitted or at its own parameters) or the inflation's, when no rest height was searched
        model_for = None
        if searched is None:
            builder = inflated_rest_model if name == "nonlinear-inflated-rest" else simulator_rest_model
            model_for = partial(builder, stiffness=stiffness, poisson=poisson)
        label = name
        if name == "nonlinear-prestressed":
            label = f"nonlinear, rest height {ratio:g} (of {len(ratios)})"
        elif name == "nonlinear-inflated-rest":
            label = "nonlinear, rest shape of the inflation"
        elif name == "nonlinear-simulator-rest":
            label = "nonlinear, the simulator's rest shape"
        elif name == "simulator-own":
            label = "the simulator's rest shape and parameters"
        normal, shear = percent_of_peak(errors := model_only_errors(held_out, calibration, model_for))
        line = (f"{label:<40} {stiffness:8.0f} {poisson:7.2f} {scale * 1e3:11.1f} {loss:9.4f} {normal:8.1f} "
                f"{shear:7.1f} {errors['vector_rmse_n']:8.3f} {seconds:6.0f}")
        for directories in fresh.values():
            fresh_normal, fresh_shear = percent_of_peak(model_only_errors(directories, calibration, model_for))
            line += f" {fresh_normal:14.1f} / {fresh_shear:5.1f}"
        print(line, flush=True)


if __name__ == "__main__":
    main()

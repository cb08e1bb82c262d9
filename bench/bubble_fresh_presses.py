"""The simulated bubble's calibrations on freshly simulated presses: force-vector error and gain.

Run: ``.venv/bin/python bench/bubble_fresh_presses.py [--seed 2027] [--calibration FILE ...]``
(about 3 minutes on one core; writes under ``out/bench/fresh-presses/``; ``--calibration`` runs
the given files instead of the shipped ones). With several seeds (``--seed 2027 2028 2030``) it
prints one line per calibration instead: each seed's force-vector error and verdict, their median,
and the gains of all their presses (group-sparse as each file streams, with its own refit where
it records one; no plot).

1. Simulates one press of each indenter with a seed no shipped file used (``tars simulate
   bubble --presses 1 --seed SEED --width 160 --height 120 --frame-every 40``, the shipped
   recordings' settings; 5 presses x 20 frames), unless that folder already holds them.
2. Runs each shipped simulated-bubble calibration, ``data/calibrations/sim-bubble.json``
   (linear), ``sim-bubble-nonlinear.json`` (``tars calibrate ... --membrane nonlinear``),
   ``sim-bubble-nonlinear-scaled.json`` (the same plus ``--force-scaled-sparsity``: each
   frame's lambda follows the previous frame's force, `tactile.bubble.sensor`) and
   ``sim-bubble-prestressed.json`` (the nonlinear command plus ``--rest-height-ratios``: the
   rest shape the reference was inflated from, searched) and ``sim-bubble-prestressed-scaled.json``
   (that plus ``--force-scaled-sparsity``) and ``sim-bubble-equilibrium.json`` (the nonlinear,
   force-scaled command about an equilibrium reference, ``--lift-equilibrium-reference``: the
   inflation of a stress-free dome fitted to the reference depth) and ``sim-bubble-refit.json``
   (that command plus ``--refit support``: each frame's shrinkage removed by `fem.debias`'s
   support refit, in the fit as in the stream; all fitted on 4 frames of the first shipped press
   of each indenter, the commands are in the files), through the RGB-D front end over the fresh
   presses, group-sparse alone and, for the files without a refit of their own, with the
   "support+ring" refit of `fem.debias` (``estimate(debias="support+ring")``). It prints the force-vector RMSE as %
   of the largest true |F|, the normal / shear RMSE as % of their peaks (split along the
   estimated contact normal, as ``tars demo`` prints them), and each press's magnitude gain:
   the least-squares slope of estimated on true |F| through the origin, over the press's valid
   frames, and over its light frames (true |F| from 0.05 N to half the press's peak).
   Then the same calibrations fed the simulator's own displacements and pressure on its mesh
   (`calibration.bubble_estimates.model_only_estimates`), their force-vector RMSE and each
   press's gains beside its peak |F|: what the camera adds or hides.
3. Writes ``magnitudes.png`` (or ``--plot``; `docs/soft-bubble.md` shows ``--plot
   data/results/bubble-fresh-presses.png``): estimated against true |F| over every fresh
   frame, per estimator.
"""

import argparse
import sys
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from calibration.bubble import Calibration  # noqa: E402
from calibration.bubble_estimates import model_only_estimates  # noqa: E402
from calibration.errors import error_table  # noqa: E402
from tactile.bubble import load_sensor, open_recording  # noqa: E402
from tactile.sim.bubble_commands import INDENTER_SIZES, simulate_recordings  # noqa: E402

DATA = ROOT / "data"
LIGHT_FRACTION = 0.5  # frames with true |F| below this share of their press's peak are "light"
LIGHT_FLOOR_N = 0.05  # and above this (the frames out of contact are left out of the light gain)
GAIN_RANGE = (0.85, 1.15)  # the bound on every press's magnitude gain
FORCE_TARGET = 7.0  # % of peak |F|, the force-vector target


def fresh_recordings(folder: Path, seed: int) -> list[Path]:
    """One fresh press per indenter under ``folder`` (simulated when missing)."""
    expected = [folder / f"sim-{kind}-0" for kind in INDENTER_SIZES]
    if not all((path / "ground_truth.npz").exists() for path in expected):
        simulate_recordings(folder, presses=1, seed=seed, width=160, height=120, frame_every=40)
    return expected


def streamed(directory: Path, calibration: Calibration):
    """One press streamed through the calibrated sensor (`BubbleSensor.process`): (sensor, {row:
    (estimate, observation)} over its valid frames, true net forces (F, 3) N of every row)."""
    recording = open_recording(directory)
    sensor = calibration.calibrated_sensor(recording, load_sensor(directory / "sensor.json"))
    description = sensor.description
    pressures = description.pressure_pa(recording.column(description.pressure_column))
    mount = description.force_torque
    truth = mount.forces_in_sensor(np.column_stack([recording.column(c) for c in mount.columns[:3]]))
    frames = {}
    for row, frame in enumerate(recording.frames):
        result = sensor.process(recording.color(frame), recording.depth(frame, description.depth_unit_m),
                                float(pressures[row]))
        if result.estimate is not None:
            frames[row] = (result.estimate, result.observation)
    return sensor, frames, truth


def press_estimates(directory: Path, calibration: Calibration, debias: bool):
    """Net forces of one press streamed through the calibrated sensor (`streamed`), or their
    refits: (estimated (F, 3) N, true (F, 3) N, contact normals (F, 3)) over its valid frames."""
    sensor, frames, truth = streamed(directory, calibration)
    estimated, kept, normals = [], [], []
    for row, (estimate, observation) in frames.items():
        if debias:  # the refit of this frame's sparse estimate, warm-started from it
            delta_p = estimate.delta_p
            estimate = sensor.model.estimate(sensor.displacements(observation, delta_p), delta_p,
                                             sparsity=estimate.sparsity, initial=estimate, debias="support+ring",
                                             method=sensor.config.solve_method)
        estimated.append(estimate.net_force)
        kept.append(truth[row])
        normals.append(estimate.contact_normal)
    return np.array(estimated), np.array(kept), np.array(normals)


def gain(estimated, truth, rows=None) -> float:
    """Least-squares slope of estimated on true |F| through the origin (over ``rows``)."""
    e, t = np.linalg.norm(estimated, axis=1), np.linalg.norm(truth, axis=1)
    if rows is not None:
        e, t = e[rows], t[rows]
    return float(e @ t / (t @ t)) if len(t) and t @ t > 0 else float("nan")


def score(presses) -> dict:
    """Pooled errors (% of peaks) and per-press gains of [(name, estimated, truth, normals)]."""
    table = error_table(np.concatenate([p[1] for p in presses]), np.concatenate([p[2] for p in presses]),
                        normals=np.concatenate([p[3] for p in presses]))
    gains, light = {}, {}
    for name, estimated, truth, _ in presses:
        magnitude = np.linalg.norm(truth, axis=1)
        gains[name] = gain(estimated, truth)
        light[name] = gain(estimated, truth, np.flatnonzero((magnitude > LIGHT_FLOOR_N)
                                                             & (magnitude < LIGHT_FRACTION * magnitude.max())))
    return {"vector_pct": 100 * table["vector_rmse_n"] / table["peak_n"], "vector_n": table["vector_rmse_n"],
            "peak_n": table["peak_n"],
            "normal_pct": 100 * table["normal_rmse_n"] / table["peak_normal_n"],
            "shear_pct": 100 * table["shear_rmse_n"] / table["peak_shear_n"],
            "gains": gains, "light_gains": light, "frames": table["n"]}


def plot(results: dict, path: Path) -> None:
    """Estimated against true |F| per estimator (one panel each, in the order of ``results``, two to a
    row; one colour per press)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = 2
    rows = -(-len(results) // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(3.8 * columns, 3.6 * rows), sharex=True, sharey=True,
                                squeeze=False)
    top = max(np.linalg.norm(p[2], axis=1).max() for presses, _ in results.values() for p in presses) * 1.1
    for axis, (label, (presses, figures)) in zip(axes.ravel(), results.items()):
        for name, estimated, truth, _ in presses:
            axis.scatter(np.linalg.norm(truth, axis=1), np.linalg.norm(estimated, axis=1), s=10,
                         label=f"{name.removeprefix('sim-').removesuffix('-0')} {figures['gains'][name]:.2f}")
        axis.plot([0, top], [0, top], "k-", lw=0.8)
        for bound in GAIN_RANGE:
            axis.plot([0, top], [0, bound * top], "k:", lw=0.6)
        calibration, estimator = label.rsplit(", ", 1)
        axis.set_title(f"{calibration}\n{estimator}: vector RMSE {figures['vector_pct']:.1f}% of peak", fontsize=8)
        axis.legend(fontsize=7, title="press, gain", title_fontsize=7, loc="upper left")
    for index in range(len(results), rows * columns):  # an odd count of estimators leaves the last panel empty
        axes[-1][index % columns].set_visible(False)
        if rows > 1:  # the panel above it then shows the x axis
            axes[-2][index % columns].xaxis.set_tick_params(labelbottom=True)
            axes[-2][index % columns].set_xlabel("true |F| (N)")
    for axis in axes[-1]:
        axis.set_xlabel("true |F| (N)")
    for axis in axes[:, 0]:
        axis.set_ylabel("estimated |F| (N)")
    axes[0][0].set_xlim(0, top)
    axes[0][0].set_ylim(0, top)
    figure.tight_layout()
    temporary = path.with_name(path.stem + ".partial.png")
    figure.savefig(temporary, dpi=120)
    plt.close(figure)
    temporary.replace(path)


def meets_target(figures: dict) -> bool:
    """The issue's fresh-press target on `score`'s figures: force-vector RMSE within FORCE_TARGET
    and every press's gain inside GAIN_RANGE."""
    inside = all(GAIN_RANGE[0] <= g <= GAIN_RANGE[1] for g in figures["gains"].values())
    return figures["vector_pct"] <= FORCE_TARGET and inside


def summarise_seeds(out: Path, seeds: list[int], calibrations: dict) -> None:
    """Per calibration, as its sensor streams (group-sparse, with the file's own refit where it
    records one): each seed's force-vector RMSE (% of that seed's peak) and verdict, their median,
    and the per-press gains of all the seeds' presses."""
    folders = {seed: fresh_recordings(out / f"seed-{seed}", seed) for seed in seeds}
    print(f"fresh presses: seeds {' '.join(map(str, seeds))}, one press per indenter each; group-sparse "
          f"(with each file's own refit); "
          f"force-vector RMSE % of each seed's peak |F| (target {FORCE_TARGET:g}%, every gain in "
          f"{GAIN_RANGE[0]:g}-{GAIN_RANGE[1]:g}; * missed), then (RMSE / peak |F| N)")
    for label, calibration in calibrations.items():
        errors, cells, gains, met = [], [], [], 0
        for seed, directories in folders.items():
            figures = score([(d.name, *press_estimates(d, calibration, False)) for d in directories])
            verdict = meets_target(figures)
            met += verdict
            errors.append(figures["vector_pct"])
            cells.append(f"{figures['vector_pct']:.1f}{'' if verdict else '*'} "
                         f"({figures['vector_n']:.2f}/{figures['peak_n']:.2f} N)")
            gains += figures["gains"].values()
        inside = sum(GAIN_RANGE[0] <= g <= GAIN_RANGE[1] for g in gains)
        print(f"{label:>26s} | {' '.join(cells)} | median {np.median(errors):.1f}% | met on {met} of {len(seeds)} | "
              f"gains {min(gains):.2f}-{max(gains):.2f}, {inside} of {len(gains)} presses inside", flush=True)


def shipped_calibrations() -> dict:
    """The shipped simulated-bubble calibrations, by label."""
    folder = DATA / "calibrations"
    return {"linear": Calibration.load(folder / "sim-bubble.json"),
            "nonlinear": Calibration.load(folder / "sim-bubble-nonlinear.json"),
            "nonlinear, force-scaled": Calibration.load(folder / "sim-bubble-nonlinear-scaled.json"),
            "nonlinear, pre-stressed": Calibration.load(folder / "sim-bubble-prestressed.json"),
            "pre-stressed, force-scaled": Calibration.load(folder / "sim-bubble-prestressed-scaled.json"),
            "equilibrium reference, force-scaled": Calibration.load(folder / "sim-bubble-equilibrium.json"),
            "equilibrium, support refit": Calibration.load(folder / "sim-bubble-refit.json")}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, nargs="+", default=[2027],
                        help="seed of the fresh presses (the shipped ones: 0); with several, one line per "
                             "calibration (as each file streams): each seed's error and verdict, their median, and the "
                             "gains of all their presses")
    parser.add_argument("--out", default=str(ROOT / "out" / "bench" / "fresh-presses"), help="working folder")
    parser.add_argument("--plot", default=None, help="where to write the plot (default: OUT/magnitudes.png)")
    parser.add_argument("--calibration", nargs="+", type=Path, default=None, metavar="FILE",
                        help="run these calibration files (labelled by name) instead of the shipped ones")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    calibrations = shipped_calibrations() if args.calibration is None else {
        path.stem: Calibration.load(path) for path in args.calibration}
    import mujoco

    print(f"{common.machine_line()}, mujoco {mujoco.__version__} (the fresh presses are simulated on this machine)")
    if len(args.seed) > 1:
        summarise_seeds(out, args.seed, calibrations)
        return 0
    seed = args.seed[0]
    directories = fresh_recordings(out / f"seed-{seed}", seed)
    print(f"fresh presses: seed {seed}, {len(directories)} presses; gains: slope of estimated on true |F| "
          f"(all frames / light frames, true |F| {LIGHT_FLOOR_N:g} N to {LIGHT_FRACTION:g} x the press's peak)")
    print(f"{'calibration':>26s} {'estimate':>27s} | {'E*t':>5s} | vector % | normal % | shear % | gains")
    results = {}
    for label, calibration in calibrations.items():
        own_refit = calibration.front_end_config().refit  # a file calibrated with a refit streams with it
        for debias in (False,) if own_refit else (False, True):
            presses = [(d.name, *press_estimates(d, calibration, debias)) for d in directories]
            figures = score(presses)
            refit = own_refit or ("support+ring" if debias else None)
            estimator = f"group-sparse + {refit}" if refit else "group-sparse"
            results[f"{label}, {estimator}"] = (presses, figures)
            gains = ", ".join(f"{figures['gains'][n]:.2f}/{figures['light_gains'][n]:.2f}" for n, *_ in presses)
            verdict = "met" if meets_target(figures) else "missed"
            print(f"{label:>26s} {estimator:>27s} | {calibration.stiffness:5.0f} | {figures['vector_pct']:8.1f} | "
                  f"{figures['normal_pct']:8.1f} | {figures['shear_pct']:7.1f} | {gains} ({verdict})", flush=True)
    for k, (label, calibration) in enumerate(calibrations.items()):
        exact = model_only_estimates(directories, calibration)
        if k == 0:
            print("the presses' peak |F|, N: " + ", ".join(f"{np.linalg.norm(truth, axis=1).max():.2f}"
                                                          for _, truth, _ in exact))
        figures = score([(d.name, *press) for d, press in zip(directories, exact)])
        gains = ", ".join(f"{g:.2f}/{figures['light_gains'][n]:.2f}" for n, g in figures["gains"].items())
        print(f"{label:>26s}, the simulator's own displacements (no camera), same calibration: vector "
              f"{figures['vector_pct']:.1f}% of peak, gains {gains}")
    path = Path(args.plot) if args.plot else out / "magnitudes.png"
    plot(results, path)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

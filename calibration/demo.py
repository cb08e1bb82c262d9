"""The sensing half of ``tars demo`` (the command itself, with the policies, is `policy.demo`).

1. Model check: a generated bubble, a simulated indentation (forces put on the membrane,
   displacements from a forward solve plus camera-like noise) and the direct and
   group-sparse estimates recovering the net force.
2. Simulated soft bubble (the MuJoCo recordings in ``data/recordings``): calibrate on the
   first press of each indenter, estimate every other press through the RGB-D front end,
   and compare with the simulator's contact force, normal and shear apart; the same with
   the simulator's own displacements (no camera) separates front-end from model error.
3. Real press (when ``TARS_PUNYO_PRESS`` names the punyo-press dataset): the shipped
   calibration on the frames it was not fitted on, against the wrist F/T sensor.
4. GelSight Mini: presses of the held-out indenter family, simulated and rendered afresh,
   read by the shipped CNN and adjustment, against the simulator's wrench.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

DEFAULT_OUT = Path("out/demo")
DATA = Path(__file__).resolve().parent.parent / "data"
NOISE = 1e-4  # m, displacement noise added to the forward solve of the model check
SPARSITY = 3e-5  # m^2/N, lambda of the model check
CALIBRATION_ROWS = "4:20:4"  # frames of each calibration press (5 presses x 4 = 20 frames)
GELSIGHT_PRESSES = 40
GELSIGHT_SEED = 11  # no training or test set uses it


def add_demo_arguments(parser: argparse.ArgumentParser) -> None:
    from calibration.bubble import MEMBRANE_CHOICES
    from fem.debias import REFITS

    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the model check's noise")
    parser.add_argument("--data", type=Path, default=DATA, help="shipped data folder (default: the project's)")
    parser.add_argument("--membrane", choices=MEMBRANE_CHOICES, default="linear",
                        help="membrane model of the simulated bubble's calibration: linear, nonlinear, or auto "
                             "(both fitted, the lower loss kept) (default: %(default)s)")
    parser.add_argument("--rest-height-ratios", type=float, nargs="+", default=[1.0],
                        help="the nonlinear model's rest shapes searched, shares of the reference dome's height "
                             "(CalibrationConfig.rest_height_ratios; default: 1, the reference unstressed)")
    parser.add_argument("--equilibrium-reference", action="store_true",
                        help="the simulated bubble's reference mesh is the inflation of a stress-free dome fitted "
                             "to the reference depth (LiftConfig.equilibrium_reference), instead of the fitted dome")
    parser.add_argument("--refit", choices=REFITS, default=None,
                        help="the simulated bubble's group-sparse estimates refitted to remove their shrinkage "
                             "(fem.debias; FrontEndConfig.refit), in its calibration's fit as in its stream "
                             "(default: none)")


def run_model_check(out: Path, rng: np.random.Generator) -> dict:
    """Simulated indentation of a 390-vertex dome; prints recovered vs true net force, writes a PNG."""
    from fem import BubbleModel, elliptic_dome
    from fem.synthetic import gaussian_press_forces
    from tactile.plots import plot_pressure_map

    vertices, triangles, rim = elliptic_dome(390)
    model = BubbleModel(vertices, triangles, rim, stiffness=800.0, poisson=0.5)
    contact_point = vertices[np.argmax(vertices[:, 2])] + [0.01, 0.005, 0.0]
    forces = gaussian_press_forces(model, contact_point, peak_pressure=8000.0, radius=0.009,
                                   shear=(0.15, -0.05, 0.0))
    delta_p = 350.0
    displacements = model.displacements_under(forces, delta_p)
    observed = displacements + rng.normal(0.0, NOISE, displacements.shape)
    observed[model.rim] = 0.0
    true_force = forces.sum(axis=0)
    rows = [("true (forward solve)", true_force, 0.0),
            ("direct, exact displacements", model.estimate(displacements, delta_p).net_force, 0.0)]
    start = time.perf_counter()
    direct = model.estimate(observed, delta_p)
    rows.append((f"direct, {NOISE * 1e3:.1f} mm noise", direct.net_force, time.perf_counter() - start))
    start = time.perf_counter()
    sparse = model.estimate(observed, delta_p, sparsity=SPARSITY)
    rows.append((f"group-sparse, lambda {SPARSITY:g}", sparse.net_force, time.perf_counter() - start))
    print(f"1. Membrane model check: {model.n_vertices}-vertex dome, E*t {model.stiffness:g} N/m, "
          f"nu {model.poisson:g}, dp {delta_p:g} Pa")
    print(f"   {'estimate':32s} {'Fx (N)':>8s} {'Fy (N)':>8s} {'Fz (N)':>8s} {'time':>9s}")
    for name, force, seconds in rows:
        timing = f"{seconds * 1e3:7.2f}ms" if seconds else ""
        print(f"   {name:32s} {force[0]:8.3f} {force[1]:8.3f} {force[2]:8.3f} {timing:>9s}")
    picture = out / "model_check_pressure.png"
    plot_pressure_map(sparse, picture, title="group-sparse estimate of a simulated press",
                      true_net_force=true_force)
    print(f"   pressure map: {picture}")
    return {"true": true_force, "direct": direct.net_force, "sparse": sparse.net_force}


def print_error_table(title: str, table: dict) -> None:
    """Per-axis RMSE and correlation, normal and shear RMSE, each beside the peak it compares to."""
    rmse, corr = table["rmse_n"], table["corr"]
    print(f"   {title} ({table['n']} frames)")
    print(f"     RMSE x/y/z {rmse[0]:.3f} / {rmse[1]:.3f} / {rmse[2]:.3f} N, correlation "
          f"{corr[0]:.3f} / {corr[1]:.3f} / {corr[2]:.3f}; force vector RMSE {table['vector_rmse_n']:.3f} N "
          f"(peak {table['peak_n']:.2f} N), magnitude correlation {table['magnitude_corr']:.3f}")
    if "normal_rmse_n" in table:
        normal_share = table["normal_rmse_n"] / max(table["peak_normal_n"], 1e-12)
        shear_share = table["shear_rmse_n"] / max(table["peak_shear_n"], 1e-12)
        print(f"     normal RMSE {table['normal_rmse_n']:.3f} N = {100 * normal_share:.1f}% of peak "
              f"{table['peak_normal_n']:.2f} N; shear RMSE {table['shear_rmse_n']:.3f} N = "
              f"{100 * shear_share:.1f}% of peak {table['peak_shear_n']:.2f} N")


def run_simulated(out: Path, data: Path, membrane: str = "linear", rest_height_ratios=(1.0,),
                  equilibrium_reference: bool = False, refit: str | None = None) -> dict:
    """Calibrate on the first press of each indenter (``membrane`` and ``rest_height_ratios``: the
    `CalibrationConfig` choices; ``equilibrium_reference``: `LiftConfig`'s; ``refit``:
    `FrontEndConfig`'s), estimate the others, print the tables."""
    from calibration.bubble import CalibrationConfig, calibrate
    from calibration.bubble_estimates import (estimate_recording, model_only_errors, pooled_errors,
                                              simulated_split)
    from calibration.commands import parse_rows, write_estimates
    from tactile.bubble import FlowConfig, FrontEndConfig, LiftConfig, load_sensor, open_recording

    description = load_sensor(data / "sensors" / "sim-bubble.json")
    fitting, held_out = simulated_split(data / "recordings")
    print(f"2. Simulated soft bubble: calibrating on {len(fitting)} presses ({CALIBRATION_ROWS} of each), "
          f"estimating {len(held_out)} others")
    # The shipped recordings are 160 x 120: the flow runs at their size, refined to their own pixels.
    front_end = FrontEndConfig(flow=FlowConfig(scale=1.0, full_resolution=True),
                               lift=LiftConfig(equilibrium_reference=equilibrium_reference), refit=refit)
    sources = []
    for directory in fitting:
        recording = open_recording(directory)
        sources.append((recording, parse_rows(CALIBRATION_ROWS, recording.n_frames)))
    ratios = tuple(float(r) for r in rest_height_ratios)
    command = "tars demo" + (f" --membrane {membrane}" if membrane != "linear" else "")
    if ratios != (1.0,):
        command += " --rest-height-ratios " + " ".join(f"{r:g}" for r in ratios)
    if equilibrium_reference:
        command += " --equilibrium-reference"
    if refit is not None:
        command += f" --refit {refit}"
    calibration = calibrate(sources, description, CalibrationConfig(membrane=membrane, rest_height_ratios=ratios),
                            front_end=front_end, progress=True, command=command)
    calibration.save(out / "sim-bubble-calibration.json")
    model = "" if calibration.membrane == "linear" else f" ({calibration.membrane} membrane)"
    if calibration.rest_height_ratio is not None:
        model += f", rest shape at {calibration.rest_height_ratio:g} of the reference's height"
    print(f"   calibrated{model}: E*t {calibration.stiffness:.0f} N/m, Poisson {calibration.poisson:.2f}, "
          f"sparsity {calibration.sparsity:.2e} m^2/N ({calibration.report['fit_seconds']:.0f} s)")
    tables = [estimate_recording(open_recording(directory), description, calibration, progress=True)
              for directory in held_out]
    write_estimates(tables[0], out / held_out[0].name, title=f"{held_out[0].name} (held out)")
    camera = pooled_errors(tables)
    print_error_table("held-out presses, RGB-D front end", camera)
    model_only = model_only_errors(held_out, calibration)
    print_error_table("held-out presses, the simulator's displacements (no camera)", model_only)
    print(f"   plots: {out / held_out[0].name}")
    return {"camera": camera, "model_only": model_only}


def run_real(out: Path, data: Path, dataset: Path) -> dict:
    """The shipped punyo-press calibration on the frames it was not fitted on."""
    from calibration.bubble import Calibration
    from calibration.bubble_estimates import estimate_recording
    from calibration.commands import write_estimates
    from tactile.bubble import load_sensor, open_recording

    description = load_sensor(data / "sensors" / "punyo-press.json")
    calibration = Calibration.load(data / "calibrations" / "punyo-press.json")
    recording = open_recording(dataset)
    print(f"3. Real press {dataset}: shipped calibration (E*t {calibration.stiffness:.0f} N/m, Poisson "
          f"{calibration.poisson:.2f}, sparsity {calibration.sparsity:.2e} m^2/N)")
    table = estimate_recording(recording, description, calibration, progress=True)
    used = {row for source in calibration.data for row in source["rows"]}
    used |= set(calibration.config.reference_frames)
    held_out = [k for k in range(recording.n_frames) if k not in used]
    errors = table.errors(held_out)
    print_error_table("frames not used for calibration, against the wrist F/T (mesh axes)", errors)
    write_estimates(table, out / "punyo-press", title="punyo-press")
    print(f"   plots: {out / 'punyo-press'}")
    return errors


def run_gelsight(out: Path) -> dict:
    """Fresh held-out-family presses through the shipped GelSight pipeline; prints the errors,
    writes a picture of the firmest press."""
    from tactile.gelsight import dataset
    from tactile.gelsight.evaluation import AXES, axis_errors
    from tactile.gelsight.pipeline import GelSightPipeline
    from tactile.plots import plot_gelsight_reading

    config = dataset.DatasetConfig(samples=GELSIGHT_PRESSES, seed=GELSIGHT_SEED, indenters="held-out")
    print(f"4. GelSight Mini: {config.samples} presses of the held-out indenter family (seed {config.seed}), "
          "the shipped CNN and adjustment")
    presses = dataset.generate(config)
    pipeline = GelSightPipeline.from_files()
    rng = np.random.default_rng(0)
    readings = [pipeline.read(image, reference, rng) for image, reference in zip(presses["images"],
                                                                                 presses["references"])]
    errors = axis_errors(np.array([r.wrench for r in readings]), presses["wrenches"])
    print("   RMSE " + ", ".join(f"{axis} {errors[axis]['rmse']:.3g} ({100 * errors[axis]['rmse_fraction']:.1f}%)"
                                 for axis in AXES) + "  (N, N*m; % of each label's range)")
    firmest = int(np.argmin(presses["wrenches"][:, 2]))
    picture = plot_gelsight_reading(out / "gelsight_press.png", presses["images"][firmest],
                                    readings[firmest], pipeline.geometry, presses["wrenches"][firmest])
    print(f"   tactile image of the firmest press with its contact points: {picture}")
    return errors


def run_sensing(args: argparse.Namespace) -> None:
    """Parts 1-4 of the demo (the sensing half) into ``args.out``."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    run_model_check(out, np.random.default_rng(args.seed))
    run_simulated(out, Path(args.data), getattr(args, "membrane", "linear"), getattr(args, "rest_height_ratios", (1.0,)),
                  getattr(args, "equilibrium_reference", False), getattr(args, "refit", None))
    dataset = os.environ.get("TARS_PUNYO_PRESS")
    if dataset and Path(dataset, "frames.csv").exists():
        run_real(out, Path(args.data), Path(dataset))
    else:
        print("3. Real press: skipped (set TARS_PUNYO_PRESS to the punyo-press dataset folder to run it)")
    run_gelsight(out)

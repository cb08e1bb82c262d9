"""``tars calibrate`` and ``tars estimate`` for soft-bubble sensors (argparse handlers)."""

from __future__ import annotations

import argparse
import csv
import io
import sys
from pathlib import Path

import numpy as np

from tactile.commands import add_config_arguments, command_line, config_from_arguments

ESTIMATE_COLUMNS = ("frame", "t_s", "fx_n", "fy_n", "fz_n", "tx_nm", "ty_nm", "tz_nm", "contact_area_m2")
TRUTH_COLUMNS = ("gt_fx_n", "gt_fy_n", "gt_fz_n")
QUALITY_COLUMNS = ("valid", "seen_fraction", "converged", "reason")
PRESSURE_MAPS = 3  # pressure-map pictures written by `tars estimate` (frames with most force)
ESTIMATE_OUTPUTS = ("estimates.csv", "force_vs_time.png", "pressure_*.png")  # `tars estimate`'s set in --out


def parse_rows(spec: str, n_frames: int | None = None) -> list[int]:
    """Rows from a spec like ``"40:60:4,62,64"`` (Python slices and integers, comma separated)."""
    rows = []
    for part in spec.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if ":" in part:
                bounds = [int(x) if x else None for x in part.split(":")]
                stop = bounds[1] if bounds[1] is not None else n_frames
                if stop is None:
                    raise ValueError("open-ended slice")
                rows += list(range(bounds[0] or 0, stop, bounds[2] if len(bounds) > 2 and bounds[2] else 1))
            else:
                rows.append(int(part))
        except ValueError as error:
            raise ValueError(f"--frames: cannot read {part!r} in {spec!r} (expected integers and a:b:c slices)") \
                from error
    return rows


def default_rows(n_frames: int, count: int, reference_frames) -> list[int]:
    """``count`` rows evenly spread over a recording, skipping the reference frames."""
    candidates = [k for k in range(n_frames) if k not in set(reference_frames)]
    picks = np.linspace(0, len(candidates) - 1, min(count, len(candidates))).round().astype(int)
    return sorted({candidates[k] for k in picks})


def add_calibrate_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``tars calibrate``; the fit's, the flow's and the lifting's settings are the
    fields of `calibration.bubble.CalibrationConfig`, `tactile.bubble.FlowConfig` and
    `tactile.bubble.LiftConfig`."""
    from calibration.bubble import CalibrationConfig
    from fem.debias import REFITS
    from fem.sparse_solver import SOLVE_METHODS
    from tactile.bubble import FlowConfig, LiftConfig

    parser.add_argument("recordings", nargs="+", type=Path, help="recording directories (punyo-press layout)")
    parser.add_argument("--sensor", required=True, type=Path, help="sensor description JSON")
    parser.add_argument("--out", required=True, type=Path, help="calibration JSON to write")
    parser.add_argument("--frames", action="append", default=None,
                        help="rows used for fitting, e.g. '40:60:4,62' (once for all recordings, or once per "
                             "recording); default: evenly spread, 20 frames in all")
    parser.add_argument("--reference-frames", default="0",
                        help="contact-free rows averaged as the reference, e.g. '0:5' (default '0')")
    add_config_arguments(parser.add_argument_group("fit (CalibrationConfig)"), CalibrationConfig,
                         exclude=("reference_frames",))
    add_config_arguments(parser.add_argument_group("optical flow (FlowConfig)"), FlowConfig, prefix="flow-")
    add_config_arguments(parser.add_argument_group("lifting to 3D (LiftConfig)"), LiftConfig, prefix="lift-")
    parser.add_argument("--solve-method", choices=SOLVE_METHODS, default="admm",
                        help="how the calibrated sensor solves each frame's group-sparse estimate "
                             "(FrontEndConfig.solve_method, recorded in the file; default 'admm'; the fit itself "
                             "uses ADMM)")
    parser.add_argument("--refit", choices=REFITS, default=None,
                        help="remove the group-sparse estimate's shrinkage by this low-rank refit (fem.debias; "
                             "FrontEndConfig.refit, recorded in the file): the fit and the calibrated sensor both "
                             "use it; default none")


def run_calibrate(args: argparse.Namespace) -> int:
    """Fit a bubble calibration, write it, print the fit report."""
    from calibration.bubble import CalibrationConfig, calibrate
    from calibration.bubble_estimates import estimate_recording
    from tactile.bubble import FlowConfig, FrontEndConfig, LiftConfig, load_sensor, open_recording
    from tactile.commands import check_output_file

    check_output_file(args.out)
    description = load_sensor(args.sensor)
    recordings = [open_recording(path) for path in args.recordings]
    for recording in recordings:
        recording.check_fits(description)
    reference = tuple(parse_rows(args.reference_frames))
    config = config_from_arguments(CalibrationConfig, args, reference_frames=reference)
    front_end = FrontEndConfig(flow=config_from_arguments(FlowConfig, args, prefix="flow-"),
                               lift=config_from_arguments(LiftConfig, args, prefix="lift-"),
                               solve_method=args.solve_method, refit=args.refit)
    if args.frames is None:
        share = max(config.max_frames // len(recordings), 1)
        rows = [default_rows(r.n_frames, share, reference) for r in recordings]
    elif len(args.frames) == 1:
        rows = [parse_rows(args.frames[0], r.n_frames) for r in recordings]
    elif len(args.frames) == len(recordings):
        rows = [parse_rows(spec, r.n_frames) for spec, r in zip(args.frames, recordings)]
    else:
        raise ValueError(f"--frames: given {len(args.frames)} times for {len(recordings)} recordings "
                         "(give it once, or once per recording)")
    calibration = calibrate(list(zip(recordings, rows)), description, config, front_end=front_end, progress=True,
                            command=command_line())
    for item in calibration.report.get("invalid_frames", []):
        print(f"warning: {item['recording']} frame {item['frame']} left out of the calibration: invalid, "
              f"{item['reason']}", file=sys.stderr)
    others = []
    for recording, used in zip(recordings, rows):
        table = estimate_recording(recording, description, calibration, progress=True)
        rest = [k for k in range(recording.n_frames) if k not in set(used) | set(reference) and table.valid[k]]
        if rest:
            others.append((table.wrench[rest, :3], table.truth[rest]))
    report = dict(calibration.report)
    if others:
        from calibration.errors import error_table

        report["other_frames"] = error_table(np.concatenate([o[0] for o in others]),
                                             np.concatenate([o[1] for o in others]))
    from dataclasses import replace

    calibration = replace(calibration, report=report)
    calibration.save(args.out)
    print(format_calibration(calibration))
    print(f"wrote {args.out}")
    return 0


def format_calibration(calibration) -> str:
    """A terminal summary of a calibration and its fit report."""
    lines = [f"sensor {calibration.sensor}: {calibration.membrane} membrane, stiffness E*t = "
             f"{calibration.stiffness:.1f} N/m, poisson = {calibration.poisson:.2f}, sparsity = "
             f"{calibration.sparsity:.3g} m^2/N"
             + (f", rest shape at {calibration.rest_height_ratio:g} of the reference's height"
                if calibration.rest_height_ratio is not None else ""),
             f"fit: {calibration.report['fit_seconds']:.1f} s, {calibration.report['evaluations']} evaluations"]
    lift = calibration.front_end.get("lift", {})
    if lift.get("equilibrium_reference"):
        lines.append(f"reference mesh: the inflation of a stress-free dome fitted at E*t {lift['rest_stiffness_n_per_m']:g} "
                     f"N/m and Poisson {lift['rest_poisson']:g}, gauge = reference pressure - "
                     f"{lift['ambient_pressure_pa']:g} Pa")
    if calibration.reference_force_n is not None:
        from tactile.bubble.sensor import SPARSITY_SHARE_FLOOR

        lines.append(f"force-scaled sparsity: the full lambda from {calibration.reference_force_n:.3g} N (the contact "
                     f"frames' median force), less in proportion below it, down to {SPARSITY_SHARE_FLOOR:g} x lambda")
    refit = calibration.front_end_config().refit
    if refit is not None:
        lines.append(f"refit: each frame's group-sparse estimate refitted on its {refit} (fem.debias), in the fit as "
                     f"in the stream")
    candidates = calibration.report.get("membrane_candidates", {})
    if len(candidates) > 1:
        lines.append("membrane models fitted on the same frames (the lower loss kept): " + "; ".join(
            f"{name} E*t {c['stiffness_n_per_m']:.0f} N/m, Huber loss {c['huber_loss_n2']:.4f} N^2, "
            f"|e| RMSE {c['vector_rmse_n']:.3f} N" for name, c in candidates.items()))
    if calibration.mount_fitted:
        lines.append("F/T mount (fitted, apart from the three parameters): rotation "
                     f"{np.round(calibration.mount.rotation, 3).tolist()}, bias "
                     f"{np.round(calibration.mount.force_bias, 3).tolist()} N, "
                     f"{calibration.report['mount_rotation_from_nominal_deg']:.1f} deg from the nominal rotation")
    for name in ("fitting_frames", "other_frames"):
        table = calibration.report.get(name)
        if table:
            lines.append(f"{name:>14}: n = {table['n']:3d}  RMSE x/y/z = "
                         + " / ".join(f"{v:.3f}" for v in table["rmse_n"])
                         + f" N  |e| RMSE = {table['vector_rmse_n']:.3f} N  corr x/y/z = "
                         + " / ".join(f"{v:.3f}" for v in table["corr"])
                         + f"  |F| corr = {table['magnitude_corr']:.3f}")
    return "\n".join(lines)


def add_estimate_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``tars estimate``."""
    parser.add_argument("recording", type=Path, help="recording directory (punyo-press layout)")
    parser.add_argument("--sensor", required=True, type=Path, help="sensor description JSON")
    parser.add_argument("--calibration", required=True, type=Path, help="calibration JSON")
    parser.add_argument("--out", required=True, type=Path, help="output directory")


def estimates_csv(table) -> str:
    """The estimates.csv text of an `EstimateTable` (mesh frame, SI units): one row per frame, an
    invalid frame's estimated columns empty, its ``valid`` 0 and its ``reason`` said."""
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(ESTIMATE_COLUMNS + (TRUTH_COLUMNS if table.truth is not None else ()) + QUALITY_COLUMNS)
    for k in range(len(table.frames)):
        valid = bool(table.valid[k])
        row = [int(table.frames[k]), f"{table.t_s[k]:.6f}"]
        if valid:
            row += [f"{v:.6f}" for v in table.wrench[k]] + [f"{table.contact_area[k]:.8f}"]
        else:
            row += [""] * (len(ESTIMATE_COLUMNS) - 2)  # no force, no contact area
        if table.truth is not None:
            row += [f"{v:.6f}" for v in table.truth[k]]
        row += [int(valid), f"{table.seen[k]:.3f}", int(bool(table.converged[k])) if valid else "", table.reasons[k]]
        writer.writerow(row)
    return stream.getvalue()


def write_estimates(table, out: Path, title: str = "") -> list[Path]:
    """Write estimates.csv, force_vs_time.png and the pressure maps of the valid frames with most
    force into the folder ``out`` as one set: staged beside it and swapped in whole
    (`tactile.files.replace_output_set`), so a re-run replaces an earlier run's set and an
    interrupted one leaves it as it was. Returns the paths written."""
    from calibration.plots import force_vs_time, pressure_map
    from tactile.files import replace_output_set, write_text_atomic

    out = Path(out)
    names = ["estimates.csv", "force_vs_time.png"]
    with replace_output_set(out, ESTIMATE_OUTPUTS) as staging:
        write_text_atomic(staging / names[0], estimates_csv(table))
        force_vs_time(table, staging / names[1], title)
        valid = table.valid_rows
        strongest = valid[np.argsort(-np.linalg.norm(table.wrench[valid, :3], axis=1))][:PRESSURE_MAPS]
        for row in strongest:
            names.append(f"pressure_{int(table.frames[row]):03d}.png")
            pressure_map(table, int(row), staging / names[-1])
    return [out / name for name in names]


def run_estimate(args: argparse.Namespace) -> int:
    """Estimate every frame of a recording and write the CSV and pictures; invalid frames and
    solves that stopped at their bound are counted on stderr and left out of the summary."""
    from calibration.bubble import Calibration
    from calibration.bubble_estimates import estimate_recording
    from tactile.bubble import load_sensor, open_recording
    from tactile.commands import check_output_folder

    check_output_folder(args.out, ESTIMATE_OUTPUTS)
    description = load_sensor(args.sensor)
    calibration = Calibration.load(args.calibration)
    if calibration.sensor != description.name:
        raise ValueError(f"{args.calibration}: calibration of sensor {calibration.sensor!r}, but "
                         f"{args.sensor} describes {description.name!r}")
    recording = open_recording(args.recording)
    table = estimate_recording(recording, description, calibration, progress=True)
    invalid = np.flatnonzero(~table.valid)
    if len(invalid) == len(table.frames):
        raise ValueError(f"{args.recording}: no frame could be read (frame {int(table.frames[0])}: "
                         f"{table.reasons[0]}); nothing written")
    if len(invalid):
        shown = ", ".join(f"{int(table.frames[k])}" for k in invalid[:10]) + (" ..." if len(invalid) > 10 else "")
        print(f"warning: {len(invalid)} of {len(table.frames)} frames invalid, written without forces and left out "
              f"of the summary and plots (frames {shown}; frame {int(table.frames[invalid[0]])}: "
              f"{table.reasons[invalid[0]]})", file=sys.stderr)
    unconverged = np.flatnonzero(table.valid & ~table.converged)
    if len(unconverged):
        print(f"warning: {len(unconverged)} frames' group-sparse solves stopped at their sweep bound before "
              f"certifying the optimum (frames {', '.join(str(int(table.frames[k])) for k in unconverged[:10])}); "
              "their forces are flagged converged=0 (stiffness or sparsity far from the data's?)", file=sys.stderr)
    written = write_estimates(table, args.out, title=f"{recording.directory.name}: net contact force")
    valid = table.valid_rows
    peak = int(valid[np.argmax(np.linalg.norm(table.wrench[valid, :3], axis=1))])
    counted = f"{len(table.frames)} frames" + (f" ({len(valid)} valid)" if len(invalid) else "")
    print(f"{counted}; peak |F| = {np.linalg.norm(table.wrench[peak, :3]):.3f} N at frame {int(table.frames[peak])}")
    if table.truth is not None:
        errors = table.errors()
        print("against ground truth" + (" (valid frames)" if len(invalid) else "") + ": RMSE x/y/z = "
              + " / ".join(f"{v:.3f}" for v in errors["rmse_n"]) + f" N, |F| corr = {errors['magnitude_corr']:.3f}")
    for path in written:
        print(f"wrote {path}")
    return 0

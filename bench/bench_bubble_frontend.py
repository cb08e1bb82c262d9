"""Speed of the soft-bubble front end, stage by stage, on the real 640x480 punyo-press frames.

Run: ``TARS_PUNYO_PRESS=../shared/datasets/punyo-press .venv/bin/python bench/bench_bubble_frontend.py``
(add ``--frames 20`` for a quicker run; ``--accuracy`` also prints the shipped calibration's errors
against the wrist F/T on the frames it was not fitted on; ``--calibration FILE`` uses another
calibration, e.g. one written by ``tars calibrate ... --membrane nonlinear``, whose membrane model
the sensor then has; ``--membrane nonlinear`` swaps the model under the calibration's parameters;
``--solve-method`` the group-sparse solve's method, `tactile.bubble.FrontEndConfig.solve_method`).
One core: BLAS and OpenCV limited to one thread. The
frames are decoded beforehand (PNG decoding is the recording's cost, not the sensor's), then
streamed in order with the shipped calibration (data/calibrations/punyo-press.json) twice, each
time through a freshly built sensor:

1. stage by stage, the steps of `BubbleSensor.process` timed separately: input checks (image,
   depth and pressure validation), flow (grey conversion + DIS), lifting (flow sampling + depth
   lifting + outlier tests), the quality verdict (local-contrast map, the printed pattern seen at
   the reference and the tracked pixels, the seen fraction), zero-force fill and the sparse
   solve (with the calibration's refit, `FrontEndConfig.refit`, when it has one); their sum per
   frame gives the stage total;
2. end to end, `BubbleSensor.read` per frame: what a user pays (the stages plus the reading's
   construction). The two passes must agree frame by frame (verdicts and wrenches), so the
   stage-by-stage mirror cannot drift from the sensor's own code.

Each pass's sensor build is timed too (`BubbleSensor.from_recording`: the reference frames, the
mesh fit, and with an equilibrium reference the stress-free dome's fit), the first time with the
imports and per-mesh caches it fills.
"""

import argparse
import os
import sys
import time
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

from fem.sparse_solver import SOLVE_METHODS

ROOT = Path(__file__).resolve().parents[1]
STAGES = ("input checks", "flow", "lifting", "verdict", "fill", "sparse solve")


def staged_process(sensor, color, depth, pressure):
    """`BubbleSensor.process` of one frame, step by step (the calls of `BubbleSensor.observe` and
    `process`, in their order); returns ``((quality, estimate or None), seconds per stage in
    STAGES order)``. `main` checks it against `BubbleSensor.read` frame by frame."""
    import dataclasses

    from tactile.bubble.lifting import Observation, window_depth
    from tactile.bubble.sensor import check_color, check_depth

    flow, tracker, need = sensor.flow, sensor.tracker, sensor.config.quality.min_seen_fraction
    t0 = time.perf_counter()
    delta_p = sensor.delta_p(pressure)
    color = check_color(color, sensor.image_shape)
    depth = check_depth(depth, sensor.image_shape, unit_m=sensor.description.depth_unit_m)
    t1 = time.perf_counter()
    gray = flow.gray(color)
    t2 = time.perf_counter()
    contrast = flow.contrast(gray)
    pattern = sensor._pattern_seen(contrast, tracker.pixels)
    t3 = time.perf_counter()
    if sensor._share(pattern) < need:  # the image shows too little of the pattern: not tracked
        depth_valid = tracker.visible & np.isfinite(window_depth(depth, tracker.pixels, tracker.config))
        nothing = np.zeros(sensor.model.n_vertices, dtype=bool)
        quality = sensor._verdict(Observation(np.zeros((sensor.model.n_vertices, 3)), nothing, depth_valid), pattern)
        return (quality, None), (t1 - t0, t2 - t1, 0.0, time.perf_counter() - t2, 0.0, 0.0)
    warm = flow.warm_state()
    dense = flow.flow_of_gray(gray)
    t4 = time.perf_counter()
    pixel_flow = flow.sample(dense, tracker.pixels)
    observation = tracker.observe(pixel_flow, depth)
    t5 = time.perf_counter()
    quality = sensor._verdict(observation, sensor._pattern_seen(contrast, tracker.pixels + pixel_flow))
    measures = dict(quality.measures)
    if not quality.valid and (measures["pattern"] < need or measures["depth"] >= need):
        flow.restore(warm)  # an invalid frame leaves the flow's warm start as it was
    t6 = time.perf_counter()
    checks, flow_s, lifting, verdict = t1 - t0, (t2 - t1) + (t4 - t3), t5 - t4, (t3 - t2) + (t6 - t5)
    if not quality.valid:
        return (quality, None), (checks, flow_s, lifting, verdict, 0.0, 0.0)
    displacements = sensor.displacements(dataclasses.replace(observation, quality=quality), delta_p)
    t7 = time.perf_counter()
    estimate = sensor.model.estimate(displacements, delta_p, sparsity=sensor.sparsity_after(sensor.last_estimate),
                                     initial=sensor.last_estimate, method=sensor.config.solve_method,
                                     debias=sensor.config.refit)
    sensor.last_estimate = estimate
    t8 = time.perf_counter()
    return (quality, estimate), (checks, flow_s, lifting, verdict, t7 - t6, t8 - t7)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60, help="frames streamed (from row 40 on; default 60)")
    parser.add_argument("--accuracy", action="store_true", help="also print the held-out force errors")
    parser.add_argument("--calibration", type=Path, default=ROOT / "data" / "calibrations" / "punyo-press.json",
                        help="calibration JSON (default: the shipped one)")
    parser.add_argument("--membrane", choices=("linear", "nonlinear"), default=None,
                        help="membrane model, replacing the calibration's (default: the calibration's own)")
    parser.add_argument("--solve-method", choices=SOLVE_METHODS, default=None,
                        help="the group-sparse solve's method, replacing the calibration's front_end.solve_method "
                             "(default: the calibration's own)")
    args = parser.parse_args()
    dataset = os.environ.get("TARS_PUNYO_PRESS")
    if not dataset or not Path(dataset, "frames.csv").is_file():
        print("TARS_PUNYO_PRESS must point at the punyo-press dataset", file=sys.stderr)
        return 2
    import cv2

    cv2.setNumThreads(1)
    from dataclasses import replace

    from calibration.bubble import Calibration
    from tactile.bubble import BubbleSensor, load_sensor, open_recording

    calibration = Calibration.load(args.calibration)
    if args.membrane is not None:
        calibration = replace(calibration, membrane=args.membrane)
    if args.solve_method is not None:
        calibration = replace(calibration, front_end={**calibration.front_end, "solve_method": args.solve_method})
    description = calibration.sensor_description(load_sensor(ROOT / "data" / "sensors" / "punyo-press.json"))
    recording = open_recording(dataset)

    def new_sensor():
        return BubbleSensor.from_recording(recording, description, calibration.reference_rows(recording),
                                           **calibration.sensor_parameters())

    rows = list(range(40, min(40 + args.frames, recording.n_frames)))
    start = time.perf_counter()
    colors = [recording.color(recording.frames[r]) for r in rows]
    depths = [recording.depth(recording.frames[r], description.depth_unit_m) for r in rows]
    decode = (time.perf_counter() - start) / len(rows)
    pressures = description.pressure_pa(recording.column(description.pressure_column))[rows]

    builds = []

    def timed_sensor():
        start = time.perf_counter()
        built = new_sensor()
        builds.append(time.perf_counter() - start)
        return built

    sensor = timed_sensor()
    stages, staged = {name: [] for name in STAGES}, []
    for color, depth, pressure in zip(colors, depths, pressures):
        frame, seconds = staged_process(sensor, color, depth, float(pressure))
        staged.append(frame)
        for name, value in zip(STAGES, seconds):
            stages[name].append(value)

    sensor = timed_sensor()
    read_seconds, readings = [], []
    for color, depth, pressure in zip(colors, depths, pressures):
        t0 = time.perf_counter()
        readings.append(sensor.read(color, depth, float(pressure)))
        read_seconds.append(time.perf_counter() - t0)
    for k, ((quality, estimate), reading) in enumerate(zip(staged, readings)):
        same = quality.valid == reading.valid and (estimate is None or np.allclose(estimate.wrench, reading.wrench,
                                                                                    rtol=1e-9, atol=1e-12))
        if not same:
            print(f"the stage-by-stage pass disagrees with BubbleSensor.read at row {rows[k]}: the bench no longer "
                  "mirrors BubbleSensor.process", file=sys.stderr)
            return 1

    print(common.machine_line() + ", OpenCV threads=1")
    print(f"{len(rows)} frames of {description.width}x{description.height} px (rows {rows[0]}-{rows[-1]}), "
          f"flow scale {sensor.config.flow.scale}, DIS preset {sensor.config.flow.preset}, "
          f"{sensor.model.n_vertices} vertices, {sensor.model.membrane} membrane, E*t {sensor.model.stiffness:.0f} N/m, "
          f"sparsity {sensor.sparsity:.3g} m^2/N, solved by {sensor.config.solve_method}"
          f"{f', {sensor.config.refit} refit' if sensor.config.refit else ''}, "
          f"{sum(r.valid for r in readings)} valid")
    print(f"  (PNG decoding, not counted: {decode * 1e3:.1f} ms/frame)")
    print(f"  sensor build  {builds[0]:.2f} s the first time (imports and per-mesh caches included), "
          f"{builds[1]:.2f} s the second")
    total = np.sum([stages[name] for name in stages], axis=0)
    for name, seconds in stages.items():
        seconds = np.array(seconds)
        print(f"  {name:<13} median {np.median(seconds) * 1e3:7.2f} ms   p90 {np.percentile(seconds, 90) * 1e3:7.2f} ms")
    print(f"  {'total':<13} median {np.median(total) * 1e3:7.2f} ms   p90 {np.percentile(total, 90) * 1e3:7.2f} ms"
          f"   -> {1.0 / np.median(total):.1f} frames/s (median)")
    read_seconds = np.array(read_seconds)
    print(f"  {'read()':<13} median {np.median(read_seconds) * 1e3:7.2f} ms   p90 "
          f"{np.percentile(read_seconds, 90) * 1e3:7.2f} ms   -> {1.0 / np.median(read_seconds):.1f} frames/s "
          "(median; BubbleSensor.read end to end)")
    if args.accuracy:
        print_accuracy(recording, description, calibration)
    return 0


def print_accuracy(recording, description, calibration) -> None:
    """Per-axis RMSE and correlation on the frames the calibration was not fitted on."""
    from calibration.bubble_estimates import estimate_recording
    from calibration.errors import error_table

    table = estimate_recording(recording, description, calibration, progress=False)
    used = {row for source in calibration.data for row in source["rows"]}
    used |= set(calibration.config.reference_frames)
    rotation = calibration.mount.rotation  # sensor_from_ft: F/T axes of a mesh-frame row vector v are v @ R
    estimated, truth = table.wrench[:, :3], table.truth
    for label, rows in (("held-out press frames 63-99", [k for k in range(63, recording.n_frames) if k not in used]),
                        ("all held-out frames", [k for k in range(recording.n_frames) if k not in used])):
        for axes, e, t in (("mesh x/y/z", estimated, truth), ("F/T x/y/z", estimated @ rotation, truth @ rotation)):
            errors = error_table(e, t, rows)
            print(f"  {label} (n={errors['n']}), {axes}: RMSE " + " / ".join(f"{v:.3f}" for v in errors["rmse_n"])
                  + " N, corr " + " / ".join(f"{v:.3f}" for v in errors["corr"])
                  + f"; |e| RMSE {errors['vector_rmse_n']:.3f} N, |F| corr {errors['magnitude_corr']:.3f}"
                  + f", peak |F| {errors['peak_n']:.2f} N")
        split = error_table(estimated, truth, rows, normals=table.contact_normal)
        print(f"  {label}: normal RMSE {split['normal_rmse_n']:.3f} N ("
              f"{100 * split['normal_rmse_n'] / split['peak_normal_n']:.1f}% of peak {split['peak_normal_n']:.2f} N), "
              f"shear RMSE {split['shear_rmse_n']:.3f} N ({100 * split['shear_rmse_n'] / split['peak_shear_n']:.1f}% "
              f"of peak {split['peak_shear_n']:.2f} N), along the estimated contact normal")


if __name__ == "__main__":
    sys.exit(main())

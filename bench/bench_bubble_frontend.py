"""Speed of the soft-bubble front end, stage by stage, on the real 640x480 punyo-press frames.

Run: ``TARS_PUNYO_PRESS=../shared/datasets/punyo-press .venv/bin/python bench/bench_bubble_frontend.py``
(add ``--frames 20`` for a quicker run; ``--accuracy`` also prints the shipped calibration's errors
against the wrist F/T on the frames it was not fitted on). One core: BLAS and OpenCV limited to one thread. The
frames are decoded beforehand (PNG decoding is the recording's cost, not the sensor's), then
streamed through the sensor in order with the shipped calibration (data/calibrations/
punyo-press.json): flow, lifting (flow sampling + depth lifting + outlier tests), zero-force
fill and the sparse solve are timed separately, and their sum per frame gives the frame rate.
"""

import argparse
import os
import sys
import time
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60, help="frames streamed (from row 40 on; default 60)")
    parser.add_argument("--accuracy", action="store_true", help="also print the held-out force errors")
    args = parser.parse_args()
    dataset = os.environ.get("TARS_PUNYO_PRESS")
    if not dataset or not Path(dataset, "frames.csv").is_file():
        print("TARS_PUNYO_PRESS must point at the punyo-press dataset", file=sys.stderr)
        return 2
    import cv2

    cv2.setNumThreads(1)
    from calibration.bubble import Calibration
    from tactile.bubble import BubbleSensor, load_sensor, open_recording

    calibration = Calibration.load(ROOT / "data" / "calibrations" / "punyo-press.json")
    description = calibration.sensor_description(load_sensor(ROOT / "data" / "sensors" / "punyo-press.json"))
    recording = open_recording(dataset)
    sensor = BubbleSensor.from_recording(recording, description, calibration.config.reference_frames,
                                         stiffness=calibration.stiffness, poisson=calibration.poisson,
                                         sparsity=calibration.sparsity, config=calibration.front_end_config())
    rows = list(range(40, min(40 + args.frames, recording.n_frames)))
    start = time.perf_counter()
    colors = [recording.color(recording.frames[r]) for r in rows]
    depths = [recording.depth(recording.frames[r], description.depth_unit_m) for r in rows]
    decode = (time.perf_counter() - start) / len(rows)
    pressures = description.pressure_pa(recording.column(description.pressure_column))[rows]
    stages = {"flow": [], "lifting": [], "fill": [], "sparse solve": []}
    previous = None
    for color, depth, pressure in zip(colors, depths, pressures):
        t0 = time.perf_counter()
        dense = sensor.flow(color)
        t1 = time.perf_counter()
        observation = sensor.tracker.observe(sensor.flow.sample(dense, sensor.tracker.pixels), depth)
        t2 = time.perf_counter()
        delta_p = float(pressure - sensor.reference_pressure_pa)
        displacements = sensor.fill(observation, sensor.model.pressure_load(delta_p))
        t3 = time.perf_counter()
        previous = sensor.model.estimate(displacements, delta_p, sparsity=sensor.sparsity, initial=previous)
        t4 = time.perf_counter()
        for name, seconds in zip(stages, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            stages[name].append(seconds)
    print(common.machine_line() + ", OpenCV threads=1")
    print(f"{len(rows)} frames of {description.width}x{description.height} px (rows {rows[0]}-{rows[-1]}), "
          f"flow scale {sensor.config.flow.scale}, DIS preset {sensor.config.flow.preset}, "
          f"{sensor.model.n_vertices} vertices, sparsity {sensor.sparsity:.3g} m^2/N")
    print(f"  (PNG decoding, not counted: {decode * 1e3:.1f} ms/frame)")
    total = np.sum([stages[name] for name in stages], axis=0)
    for name, seconds in stages.items():
        seconds = np.array(seconds)
        print(f"  {name:<13} median {np.median(seconds) * 1e3:7.2f} ms   p90 {np.percentile(seconds, 90) * 1e3:7.2f} ms")
    print(f"  {'total':<13} median {np.median(total) * 1e3:7.2f} ms   p90 {np.percentile(total, 90) * 1e3:7.2f} ms"
          f"   -> {1.0 / np.median(total):.1f} frames/s (median)")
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


if __name__ == "__main__":
    sys.exit(main())

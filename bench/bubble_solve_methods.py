"""The soft-bubble sensor's group-sparse solve methods against each other, frame by frame.

Run: ``TARS_PUNYO_PRESS=../shared/datasets/punyo-press .venv/bin/python bench/bubble_solve_methods.py
--calibration data/calibrations/punyo-press-equilibrium.json`` (default: the linear file,
``punyo-press.json``).

One sensor per method (`tactile.bubble.FrontEndConfig.solve_method`: "admm", "auto",
"active-set"), all built from the same calibration, stream the 60 real 640 x 480 frames (rows
40-99, the press included) three times. Each frame is read by every sensor before the next frame,
in an order that alternates, so the load of this shared machine falls on every method alike; each
sensor keeps its own warm starts. Printed per method: `BubbleSensor.read`'s median, 90th
percentile and largest time a frame, the share of frames over a 30 frames/s camera's 33.3 ms, the
per-frame time against the first method's (median of the paired ratios), and the largest
difference in net force from the first method's (every method certifies the same duality gap, so
this is the solver's tolerance, not a change of estimate). One thread for BLAS and OpenCV.
"""

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

from fem.sparse_solver import SOLVE_METHODS

ROOT = Path(__file__).resolve().parents[1]
BUDGET_S = 1.0 / 30.0  # a 30 frames/s camera's frame period


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calibration", type=Path, default=ROOT / "data" / "calibrations" / "punyo-press.json",
                        help="calibration JSON (default: the shipped linear one)")
    parser.add_argument("--methods", nargs="+", default=["admm", "active-set"],
                        choices=SOLVE_METHODS, help="solve methods compared (the first is the base)")
    parser.add_argument("--repeats", type=int, default=3, help="times the 60 frames are streamed (default 3)")
    args = parser.parse_args()
    dataset = os.environ.get("TARS_PUNYO_PRESS")
    if not dataset or not Path(dataset, "frames.csv").is_file():
        print("TARS_PUNYO_PRESS must point at the punyo-press dataset", file=sys.stderr)
        return 2
    if args.repeats < 1:
        print(f"--repeats: expected a positive count, got {args.repeats}", file=sys.stderr)
        return 2
    import cv2

    cv2.setNumThreads(1)
    from calibration.bubble import Calibration
    from tactile.bubble import BubbleSensor, load_sensor, open_recording

    calibration = Calibration.load(args.calibration)
    description = calibration.sensor_description(load_sensor(ROOT / "data" / "sensors" / "punyo-press.json"))
    recording = open_recording(dataset)
    rows = range(40, min(100, recording.n_frames))
    pressures = description.pressure_pa(recording.column(description.pressure_column))
    frames = [(recording.color(recording.frames[r]), recording.depth(recording.frames[r], description.depth_unit_m),
               float(pressures[r])) for r in rows]

    def sensor_for(method):
        solving = dataclasses.replace(calibration, front_end={**calibration.front_end, "solve_method": method})
        return BubbleSensor.from_recording(recording, description, solving.reference_rows(recording),
                                           **solving.sensor_parameters())

    methods = list(dict.fromkeys(args.methods))
    seconds = {m: [] for m in methods}
    forces = {m: [] for m in methods}
    for repeat in range(args.repeats):
        sensors = {m: sensor_for(m) for m in methods}
        for k, (color, depth, pressure) in enumerate(frames):
            for method in methods if (k + repeat) % 2 == 0 else methods[::-1]:
                start = time.perf_counter()
                reading = sensors[method].read(color, depth, pressure)
                seconds[method].append(time.perf_counter() - start)
                forces[method].append(reading.wrench[:3] if reading.valid else np.full(3, np.nan))

    print(common.machine_line() + ", OpenCV threads=1")
    print(f"{args.calibration.name}: {calibration.membrane} membrane, {len(frames)} frames (rows {rows[0]}-{rows[-1]}) "
          f"x {args.repeats}, every frame read by each method in turn")
    base = methods[0]
    for method in methods:
        t = np.array(seconds[method])
        ratio = np.median(t / np.array(seconds[base]))
        drift = np.nanmax(np.abs(np.array(forces[method]) - np.array(forces[base])))
        print(f"  {method:<10} read median {np.median(t) * 1e3:6.1f} ms  p90 {np.percentile(t, 90) * 1e3:6.1f} ms  "
              f"max {t.max() * 1e3:6.1f} ms  over {BUDGET_S * 1e3:.1f} ms: {np.mean(t > BUDGET_S):4.0%}  "
              f"per-frame time / {base}'s: {ratio:.2f}  net force within {drift:.1e} N of {base}'s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""What the support refit (`fem.debias`, ``FrontEndConfig.refit``) adds to a frame's estimate.

Run: ``.venv/bin/python bench/bubble_refit_cost.py`` (the shipped simulated press
``sim-box_edge-1`` through ``sim-bubble-refit.json``; with ``TARS_PUNYO_PRESS`` set, also the real
press's frames 40-99 through ``punyo-press.json``; under a minute on one core).

Each press is streamed once through its calibrated sensor to collect every valid frame's
displacements, pressure change, lambda and warm start. Then, frame by frame and in alternating
order, `fem.BubbleModel.estimate` is timed from the same warm start without the refit and with
the support refit, five times each; the median of the five is the frame's time. Printed: the
median and 90th percentile over frames of each, and of the refit's extra time, on one core.
"""

import os
import sys
import time
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

REPEATS = 5  # timings per frame and estimator; the median is kept


def stream_inputs(recording_dir: Path, calibration_path: Path, rows=None):
    """The calibrated sensor and, per valid frame of the stream: (displacements (M, 3) m, delta_p Pa,
    lambda m^2/N, the previous estimate or None)."""
    from calibration.bubble import Calibration
    from tactile.bubble import load_sensor, open_recording

    calibration = Calibration.load(calibration_path)
    recording = open_recording(recording_dir)
    sensor_file = recording_dir / "sensor.json"
    sensor = calibration.calibrated_sensor(recording, load_sensor(
        sensor_file if sensor_file.exists() else ROOT / "data" / "sensors" / f"{calibration.sensor}.json"))
    description = sensor.description
    pressures = description.pressure_pa(recording.column(description.pressure_column))
    inputs = []
    for row in rows if rows is not None else range(recording.n_frames):
        frame = recording.frames[row]
        previous = sensor.last_estimate
        result = sensor.process(recording.color(frame), recording.depth(frame, description.depth_unit_m),
                                float(pressures[row]))
        if result.estimate is not None:
            delta_p = result.estimate.delta_p
            inputs.append((sensor.displacements(result.observation, delta_p), delta_p, result.estimate.sparsity,
                           previous))
    return sensor, inputs


def timings(sensor, inputs) -> np.ndarray:
    """(frames, 2) s: each frame's median estimate time without the refit and with the support refit."""
    model, method = sensor.model, sensor.config.solve_method
    seconds = np.zeros((len(inputs), 2))
    for k, (displacements, delta_p, sparsity, previous) in enumerate(inputs):
        runs = [[], []]
        for repeat in range(REPEATS):
            for which in ((0, 1) if repeat % 2 == 0 else (1, 0)):
                start = time.perf_counter()
                model.estimate(displacements, delta_p, sparsity=sparsity, initial=previous, method=method,
                               debias="support" if which else None)
                runs[which].append(time.perf_counter() - start)
        seconds[k] = np.median(runs[0]), np.median(runs[1])
    return seconds


def report(label: str, sensor, seconds: np.ndarray) -> None:
    model = sensor.model
    print(f"{label}: {len(seconds)} valid frames, {model.n_vertices} vertices, {model.membrane} membrane, "
          f"solved by {sensor.config.solve_method}")
    for name, values in (("without the refit", seconds[:, 0]), ("support refit", seconds[:, 1]),
                         ("refit's extra", seconds[:, 1] - seconds[:, 0])):
        print(f"  {name:<18} median {np.median(values) * 1e3:6.2f} ms   p90 {np.percentile(values, 90) * 1e3:6.2f} ms")


def main() -> int:
    print(common.machine_line())
    data = ROOT / "data"
    sensor, inputs = stream_inputs(data / "recordings" / "sim-box_edge-1",
                                   data / "calibrations" / "sim-bubble-refit.json")
    report("simulated sim-box_edge-1 (160x120), sim-bubble-refit.json", sensor, timings(sensor, inputs))
    dataset = os.environ.get("TARS_PUNYO_PRESS")
    if dataset and Path(dataset, "frames.csv").exists():
        sensor, inputs = stream_inputs(Path(dataset), data / "calibrations" / "punyo-press.json", range(40, 100))
        report("real punyo-press frames 40-99 (640x480), punyo-press.json", sensor, timings(sensor, inputs))
    else:
        print("real punyo-press: skipped (set TARS_PUNYO_PRESS to the dataset folder)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

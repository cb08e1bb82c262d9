"""How well the front end's optical flow follows the simulated membrane, per flow setting.

Run: ``.venv/bin/python bench/bubble_flow_accuracy.py [--fresh-seed SEED ...]`` (about a minute on
one core).

The simulator knows where every point of the printed membrane went, so the flow can be scored
pixel by pixel before anything is lifted to 3D or solved. For each mesh vertex the camera sees,
the true pixel motion is the simulator's displaced vertex (the nearest simulator vertex's
displacement) projected with the sensor's pinhole, minus the vertex's reference pixel; the flow's
is `DenseFlow` sampled at the reference pixel, streamed frame after frame and warm-started as the
sensor runs it. Over the vertices in contact (the simulator's contact force on them) it prints,
per setting:

- the gain: the least-squares slope of the flow's motion on the true motion, per frame (median
  over frames, and the 10th percentile); 1 is right, below 1 the flow reads small;
- the median pixel error in contact, and over every visible vertex (the still membrane around
  the contact, where an error is a spurious force);
- the flow's time per frame (median, one thread).

The presses are the 15 shipped ones (``data/recordings/sim-*``, which the simulated calibrations
are fitted on and checked against), or with ``--fresh-seed`` the fresh presses of
``bench/bubble_fresh_presses.py`` (simulated when missing).
"""

import argparse
import sys
import time
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from calibration.bubble import Calibration  # noqa: E402
from tactile.bubble import FlowConfig, load_sensor, open_recording  # noqa: E402
from tactile.bubble.flow import DenseFlow  # noqa: E402
from tactile.sim.bubble_recording import read_ground_truth  # noqa: E402

SETTINGS = {  # label -> FlowConfig of the simulated 160 x 120 images
    "medium (the preset's half resolution)": FlowConfig(scale=1.0, preset="medium"),
    "medium, full resolution": FlowConfig(scale=1.0, preset="medium", full_resolution=True),
    "fast": FlowConfig(scale=1.0, preset="fast"),
    "fast, full resolution": FlowConfig(scale=1.0, preset="fast", full_resolution=True),
}
CONTACT_FORCE_N = 1e-3  # a vertex is in contact when the simulator puts more force than this on it
MIN_CONTACT_VERTICES = 5  # frames with fewer visible vertices in contact are not scored


def press_case(directory: Path, calibration: Calibration) -> dict:
    """The reference image, the tracked vertices and, per frame, the true pixel motion (M, 2) px
    and the contact mask (M,) of one simulated press."""
    from scipy.spatial import cKDTree

    recording = open_recording(directory)
    sensor = calibration.calibrated_sensor(recording, load_sensor(directory / "sensor.json"))
    description = sensor.description
    ground = read_ground_truth(directory)
    tracker = sensor.tracker
    _, nearest = cKDTree(ground.reference_vertices).query(sensor.model.vertices)
    camera_from_mesh = np.asarray(description.camera_from_mesh)
    fx, fy, cx, cy = description.pinhole
    frames = []
    for row, frame in enumerate(recording.frames):
        moved = sensor.model.vertices + ground.displacements[row][nearest]
        camera = moved @ camera_from_mesh[:3, :3].T + camera_from_mesh[:3, 3]
        true_pixels = np.column_stack([fx * camera[:, 0] / camera[:, 2] + cx, fy * camera[:, 1] / camera[:, 2] + cy])
        contact = (np.linalg.norm(ground.vertex_forces[row], axis=1)[nearest] > CONTACT_FORCE_N) & tracker.visible
        frames.append((recording.color(frame), true_pixels - tracker.pixels, contact))
    return {"reference": sensor.reference_color, "pixels": tracker.pixels, "visible": tracker.visible,
            "frames": frames}


def score(cases: list[dict], config: FlowConfig) -> dict:
    """Gains, errors and time of one flow setting over every press's frames."""
    gains, contact_errors, visible_errors, seconds = [], [], [], []
    for case in cases:
        flow = DenseFlow(case["reference"], config)
        for color, true_motion, contact in case["frames"]:
            start = time.perf_counter()
            dense = flow(color)
            seconds.append(time.perf_counter() - start)
            motion = flow.sample(dense, case["pixels"])
            error = np.linalg.norm(motion - true_motion, axis=1)
            visible_errors.append(np.median(error[case["visible"]]))
            if contact.sum() >= MIN_CONTACT_VERTICES:
                true, seen = true_motion[contact], motion[contact]
                gains.append(np.sum(seen * true) / np.sum(true * true))
                contact_errors.append(np.median(error[contact]))
    return {"gain": np.median(gains), "gain_p10": np.percentile(gains, 10),
            "contact_px": np.median(contact_errors), "visible_px": np.median(visible_errors),
            "ms": 1e3 * np.median(seconds)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fresh-seed", type=int, nargs="+", default=None,
                        help="score the fresh presses of these seeds instead of the shipped ones")
    parser.add_argument("--calibration", default=str(ROOT / "data" / "calibrations" / "sim-bubble.json"),
                        help="the calibration whose sensor tracks the vertices (the flow does not depend on it)")
    parser.add_argument("--out", default=str(ROOT / "out" / "bench" / "fresh-presses"),
                        help="folder of the fresh presses")
    args = parser.parse_args()
    if args.fresh_seed:
        from bubble_fresh_presses import fresh_recordings

        directories = [d for seed in args.fresh_seed
                       for d in fresh_recordings(Path(args.out) / f"seed-{seed}", seed)]
        source = f"fresh presses, seeds {' '.join(map(str, args.fresh_seed))}"
    else:
        directories = sorted((ROOT / "data" / "recordings").glob("sim-*"))
        source = "the 15 shipped simulated presses"
    calibration = Calibration.load(args.calibration)
    print(common.machine_line())
    cases = [press_case(directory, calibration) for directory in directories]
    print(f"{source}: flow against the simulator's pixel motion, over the visible vertices in contact")
    print(f"{'flow setting':>38} | gain (10th pct) | contact err px | visible err px | ms/frame")
    for label, config in SETTINGS.items():
        r = score(cases, config)
        print(f"{label:>38} | {r['gain']:.2f} ({r['gain_p10']:.2f})     | {r['contact_px']:14.2f} | "
              f"{r['visible_px']:14.3f} | {r['ms']:8.2f}")
    scored = sum(contact.sum() >= MIN_CONTACT_VERTICES for case in cases for _, _, contact in case["frames"])
    print(f"({scored} frames with at least {MIN_CONTACT_VERTICES} visible vertices in contact)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

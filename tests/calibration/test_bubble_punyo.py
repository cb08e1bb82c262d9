"""The bubble pipeline on the real punyo-press recording (set TARS_PUNYO_PRESS to its folder).

Error bounds are the figures measured with the shipped files, plus a margin: see the comments.
"""

import csv
import os
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cv2")

from calibration.bubble import Calibration, CalibrationConfig, calibrate  # noqa: E402
from calibration.bubble_estimates import estimate_recording  # noqa: E402
from tactile.bubble import BubbleSensor, load_sensor, open_recording  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
DATASET = os.environ.get("TARS_PUNYO_PRESS")
pytestmark = pytest.mark.skipif(not DATASET or not Path(DATASET, "frames.csv").is_file(),
                                reason="TARS_PUNYO_PRESS does not point at the punyo-press dataset")
PRESS = range(63, 100)  # frames of the press in the public part of the recording


@pytest.fixture(scope="module")
def recording():
    return open_recording(DATASET)


@pytest.fixture(scope="module")
def description():
    return load_sensor(ROOT / "data" / "sensors" / "punyo-press.json")


@pytest.fixture(scope="module")
def shipped():
    return Calibration.load(ROOT / "data" / "calibrations" / "punyo-press.json")


@pytest.fixture(scope="module")
def shipped_table(recording, description, shipped):
    """The shipped linear calibration's estimates over the whole recording."""
    return estimate_recording(recording, description, shipped, progress=False)


def held_out_press(calibration):
    used = {row for source in calibration.data for row in source["rows"]}
    return [k for k in PRESS if k not in used]


def test_reference_mesh_fits_the_reference_depth(recording, description):
    sensor = BubbleSensor.from_recording(recording, description, reference_frames=range(5))
    reference = np.load(Path(DATASET) / "mesh_equalized.npz")["points"]
    # The dataset's own mesh is only used as a check: its top is 30.7 mm above the rim plane.
    top = reference[:, 2].max() - description.rim_z
    assert abs(sensor.mesh_fit.height - top) < 1.5e-3
    assert sensor.mesh_fit.median_residual < 0.5e-3  # measured 0.30 mm
    assert sensor.tracker.visible.sum() > 0.8 * sensor.model.interior.sum()  # measured 288 of 320


def test_the_stress_free_dome_fit_does_not_move_with_a_pascal_of_gauge(recording, description):
    """The equilibrium reference's dome fit on the real reference depth, at the E*t the shipped
    file's scan chose (1600 N/m) and at the one it chose before the fit searched a grid (1300),
    with the gauge moved by 2 Pa (0.04%): the choice's misfit stays within 0.01 mm and below the
    other's (measured 0.916-0.917 against 0.963-0.997 mm). A single
    least-squares start (before the grid search) moved 1300 N/m's misfit from 0.986 to 1.082 mm
    and 1600's from 1.235 to 1.474 under the same change, and the scan chose 1100, 1300 or 1600 N/m
    (`bench/bubble_rest_dome_scan.py`)."""
    from calibration.bubble import reference_inflation
    from tactile.bubble.lifting import LiftConfig
    from tactile.bubble.mesh_fit import fit_equilibrium_mesh

    points, dome, gauge = reference_inflation(recording, description, range(5), LiftConfig())
    misfit = {(stiffness, offset): fit_equilibrium_mesh(description, points, dome, gauge + offset, stiffness,
                                                        0.45)[4].depth_rms
              for stiffness in (1300.0, 1600.0) for offset in (0.0, 2.0)}
    assert abs(misfit[1600.0, 2.0] - misfit[1600.0, 0.0]) < 1e-5, misfit
    for offset in (0.0, 2.0):
        assert misfit[1600.0, offset] < misfit[1300.0, offset], misfit


def test_shipped_calibration_beats_the_reference(recording, shipped, shipped_table):
    table = shipped_table
    assert len(table.frames) == recording.n_frames
    errors = table.errors(held_out_press(shipped))
    # The reference implementation: 0.44 N RMSE of the force vector over the press, |F|
    # correlation 0.99. Measured here on the held-out press frames: 0.26 N, see the README.
    assert errors["vector_rmse_n"] < 0.32, errors
    assert max(errors["rmse_n"]) < 0.22, errors
    assert errors["magnitude_corr"] > 0.97, errors
    assert shipped.mount_fitted and shipped.report["mount_rotation_from_nominal_deg"] > 30


def test_shipped_equilibrium_calibration_reads_the_held_out_press_better(recording, description, shipped,
                                                                         shipped_table):
    """`punyo-press-equilibrium.json` (the command in it: ``--membrane auto
    --lift-equilibrium-reference``) chose the nonlinear membrane, pre-stressed from the stress-free
    dome whose inflation is the reference depth, for its lower loss on the 20 frames, and it reads
    the held-out press frames better than the shipped linear file (measured 0.233 against
    0.261 N; the nonlinear model about the depth-fitted dome read 0.728 N)."""
    calibration = Calibration.load(ROOT / "data" / "calibrations" / "punyo-press-equilibrium.json")
    candidates = calibration.report["membrane_candidates"]
    assert calibration.membrane == "nonlinear" and calibration.front_end["lift"]["equilibrium_reference"]
    assert candidates["nonlinear"]["huber_loss_n2"] < candidates["linear"]["huber_loss_n2"], candidates
    scan = calibration.report["rest_stiffness_depth_rms_m"]  # the dome's E*t, chosen by the reference depth's misfit
    assert f'{calibration.front_end["lift"]["rest_stiffness_n_per_m"]:g}' == min(scan, key=scan.get)
    rows = held_out_press(calibration)
    assert rows == held_out_press(shipped)
    errors = estimate_recording(recording, description, calibration, progress=False).errors(rows)
    linear = shipped_table.errors(rows)
    assert errors["vector_rmse_n"] < 0.245, errors  # measured 0.233 N
    assert errors["vector_rmse_n"] < linear["vector_rmse_n"] - 0.02, (errors, linear)
    assert errors["magnitude_corr"] > 0.98, errors


def test_quick_calibration_from_eight_frames(recording, description):
    """With force-scaled sparsity: its reference is the median true |F| of the fitting frames in
    contact, the six inside the press (52 and 58 come before it)."""
    rows = [52, 58, 64, 68, 72, 80, 88, 96]
    config = CalibrationConfig(reference_frames=(0, 1, 2, 3, 4), stiffness_bounds=(1000.0, 9000.0),
                               stiffness_steps=3, poisson_grid=(0.3,), sparsity_scales_m=(3.0e-3,),
                               refine_steps=2, force_scaled_sparsity=True)
    calibration = calibrate([(recording, rows)], description, config)
    assert 1000.0 < calibration.stiffness < 8000.0  # the shipped fit: ~3000 N/m
    mount = calibration.sensor_description(description).force_torque
    truth = mount.forces_in_sensor(np.column_stack([recording.column(c) for c in mount.columns[:3]]))
    pressed = [row for row in rows if row in PRESS]
    assert calibration.reference_force_n == pytest.approx(np.median(np.linalg.norm(truth[pressed], axis=1)), rel=1e-9)
    table = estimate_recording(recording, description, calibration, progress=False)
    errors = table.errors([k for k in PRESS if k not in rows])
    assert errors["vector_rmse_n"] < 0.40, errors  # measured 0.297 N (0.307 N with a fixed lambda)


def test_auto_keeps_the_linear_membrane_on_the_real_press(recording, description):
    # Both membrane models fitted on the same eight frames: the linear one fits the real press
    # better (measured: Huber loss 0.054 against 0.164 N^2, net-force RMSE 0.38 against 1.05 N;
    # on the shipped calibration's 20 frames 0.043 against 0.092), so auto keeps it.
    config = CalibrationConfig(reference_frames=(0, 1, 2, 3, 4), stiffness_bounds=(1000.0, 9000.0),
                               stiffness_steps=3, poisson_grid=(0.3,), sparsity_scales_m=(3.0e-3,),
                               refine_steps=2, membrane="auto")
    calibration = calibrate([(recording, [52, 58, 64, 68, 72, 80, 88, 96])], description, config)
    candidates = calibration.report["membrane_candidates"]
    assert calibration.membrane == "linear" and set(candidates) == {"linear", "nonlinear"}
    assert candidates["nonlinear"]["huber_loss_n2"] > 1.5 * candidates["linear"]["huber_loss_n2"], candidates


def test_refuses_contact_free_frames(recording, description):
    with pytest.raises(ValueError, match="show contact"):
        calibrate([(recording, list(range(5, 25)))], description, CalibrationConfig(reference_frames=(0,)))


def test_longer_take_works_with_the_shipped_files(tmp_path, recording, description, shipped):
    """A recording with frames beyond 99 (here: the last ten repeated) runs unchanged."""
    extra = 10
    directory = tmp_path / "longer"
    (directory / "frames").mkdir(parents=True)
    (directory / "camera.npz").symlink_to(Path(DATASET, "camera.npz").resolve())
    source_rows = list(range(recording.n_frames)) + list(range(recording.n_frames - extra, recording.n_frames))
    with open(Path(DATASET) / "frames.csv", newline="") as stream:
        header, *rows = list(csv.reader(stream))
    with open(directory / "frames.csv", "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        for frame, source in enumerate(source_rows):
            row = list(rows[source])
            row[0], row[1] = str(frame), f"{frame / 30.0:.6f}"
            writer.writerow(row)
            for kind in ("color", "depth"):
                (directory / "frames" / f"{kind}_{frame:03d}.png").symlink_to(
                    Path(DATASET, "frames", f"{kind}_{source:03d}.png").resolve())
    longer = open_recording(directory)
    table = estimate_recording(longer, description, shipped, progress=False)
    assert len(table.frames) == recording.n_frames + extra
    tail = table.errors(range(recording.n_frames, recording.n_frames + extra))
    assert tail["vector_rmse_n"] < 0.4, tail

"""Fault class 1: a frame the sensor cannot see is flagged, never read as zero force; inputs in the
wrong unit are refused where they can be told apart; a solve that stops at its bound says so."""

import json
import time

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from fault_helpers import (SIM_CALIBRATION, SIM_RECORDING, SIM_SENSOR, copy_recording, edited_json,  # noqa: E402
                           estimate_args, force_rmse, leftovers, read_rows, snapshot, tars)
from fem import BubbleModel, UnconvergedSolveWarning, elliptic_dome  # noqa: E402
from fem.synthetic import gaussian_press_forces  # noqa: E402
from tactile.bubble import BubbleSensor, load_sensor, open_recording  # noqa: E402

H, W = 120, 160
# frame -> how it is damaged (the press peaks near frames 8-10)
DAMAGE = {7: "depth all zero", 9: "top half of the depth zero", 11: "left half of the depth zero",
          13: "depth saturated at 65535", 15: "black colour image"}


def damage(recording):
    frames = recording / "frames"

    def depth(k):
        return cv2.imread(str(frames / f"depth_{k:03d}.png"), cv2.IMREAD_UNCHANGED)

    cv2.imwrite(str(frames / "depth_007.png"), np.zeros((H, W), np.uint16))
    top = depth(9)
    top[: H // 2] = 0
    cv2.imwrite(str(frames / "depth_009.png"), top)
    left = depth(11)
    left[:, : W // 2] = 0
    cv2.imwrite(str(frames / "depth_011.png"), left)
    cv2.imwrite(str(frames / "depth_013.png"), np.full((H, W), 65535, np.uint16))
    cv2.imwrite(str(frames / "color_015.png"), np.zeros((H, W, 3), np.uint8))
    return recording


def test_dropouts_are_invalid_frames_and_the_valid_frames_keep_the_clean_rmse(tmp_path, capsys, clean_estimate):
    clean_out, damaged_out = clean_estimate, tmp_path / "damaged"
    recording = damage(copy_recording(tmp_path / "rec"))
    code, out, err = tars(capsys, *estimate_args(recording, damaged_out))
    assert code == 0
    warnings = [line for line in err if line.startswith("warning:")]
    assert len(warnings) == 1 and "5 of 20 frames invalid" in warnings[0] and "frames 7, 9, 11, 13, 15" in warnings[0]
    rows = read_rows(damaged_out / "estimates.csv")
    invalid = {int(r["frame"]): r for r in rows if r["valid"] == "0"}
    assert sorted(invalid) == sorted(DAMAGE)
    for frame, row in invalid.items():
        assert row["fx_n"] == row["fz_n"] == row["contact_area_m2"] == "", frame  # no force, not a zero force
        assert row["gt_fz_n"] != ""  # the ground truth is still written
        expected = "pattern" if "colour" in DAMAGE[frame] else "valid depth"
        assert expected in row["reason"], (frame, row["reason"])
        assert float(row["seen_fraction"]) < 0.7
    # The valid frames: the same force as the clean run to the solver's certified tolerance (the
    # warm start skips the invalid frames), and the same RMSE as the clean run over those frames.
    clean = read_rows(clean_out / "estimates.csv")
    valid = [k for k, r in enumerate(rows) if r["valid"] == "1"]
    assert len(valid) == 15 and all(r["valid"] == "1" for r in clean)
    difference = max(abs(float(rows[k][c]) - float(clean[k][c])) for k in valid for c in ("fx_n", "fy_n", "fz_n"))
    assert difference < 2e-3, difference  # measured 0.6 mN (peak force 1.4 N)
    axes_damaged, vector_damaged = force_rmse([rows[k] for k in valid])
    axes_clean, vector_clean = force_rmse([clean[k] for k in valid])
    np.testing.assert_allclose(axes_damaged, axes_clean, atol=5e-4)  # measured within 8e-5 N per axis
    assert abs(vector_damaged - vector_clean) < 5e-4  # measured 0.28384 against 0.28381 N
    summary = next(line for line in out.splitlines() if line.startswith("against ground truth (valid frames)"))
    assert "RMSE x/y/z = " + " / ".join(f"{v:.3f}" for v in axes_damaged) in summary
    # Pressure maps only of valid frames; nothing else in the folder, no temporary file anywhere.
    maps = sorted(p.name for p in damaged_out.glob("pressure_*.png"))
    assert len(maps) == 3 and not {f"pressure_{k:03d}.png" for k in DAMAGE} & set(maps)
    assert set(snapshot(damaged_out)) == {"estimates.csv", "force_vs_time.png", *maps}
    assert not leftovers(tmp_path)


@pytest.fixture(scope="module")
def sensor_and_frame():
    description = load_sensor(SIM_SENSOR)
    recording = open_recording(SIM_RECORDING)
    sensor = BubbleSensor.from_recording(recording, description, (0,))
    row = 9
    pressure = float(description.pressure_pa(recording.column(description.pressure_column))[row])
    frame = recording.frames[row]
    return sensor, recording.color(frame), recording.depth(frame, description.depth_unit_m), pressure


@pytest.mark.parametrize("case", ["zero depth", "half zero depth", "saturated depth", "black colour",
                                  "white colour"])
def test_the_sensor_returns_an_unseeable_frame_as_invalid(sensor_and_frame, case):
    sensor, color, depth, pressure = sensor_and_frame
    color, depth = color.copy(), depth.copy()
    if case == "zero depth":
        depth[:] = 0.0
    elif case == "half zero depth":
        depth[: H // 2] = 0.0
    elif case == "saturated depth":
        depth[:] = 65535 * sensor.description.depth_unit_m
    elif case == "black colour":
        color[:] = 0
    else:
        color[:] = 255
    before = sensor.last_estimate
    start = time.perf_counter()
    reading = sensor.read(color, depth, pressure)
    elapsed = time.perf_counter() - start
    assert not reading.valid and np.all(np.isnan(reading.wrench)) and not reading.in_contact
    assert reading.quality.score < reading.quality.threshold == 0.7
    assert ("pattern" if "colour" in case else "valid depth") in reading.quality.reason
    assert sensor.last_estimate is before  # not solved: the warm start is untouched
    assert elapsed < 1.0  # today's 30x slow-down came from solving garbage
    good = sensor.read(*sensor_and_frame[1:])
    assert good.valid and good.quality.score > 0.95 and np.linalg.norm(good.force) > 0.1


def test_depth_in_the_wrong_unit_is_refused(sensor_and_frame):
    sensor, color, depth, pressure = sensor_and_frame
    counts = np.round(depth / sensor.description.depth_unit_m).astype(np.uint16)
    with pytest.raises(ValueError, match=r"^depth: expected float depth in m, got a uint16 image \(raw depth counts"):
        sensor.read(color, counts, pressure)
    with pytest.raises(ValueError, match=r"^depth: depth up to .* beyond the 6.5535 m .* counts or millimetres"):
        sensor.read(color, counts.astype(np.float64), pressure)


def test_an_absolute_pressure_where_a_change_is_wanted_is_refused():
    vertices, triangles, rim = elliptic_dome(80)
    model = BubbleModel(vertices, triangles, rim)
    with pytest.raises(ValueError, match=r"^delta_p: 106000 Pa is not a pressure change .* absolute pressure"):
        model.estimate(np.zeros_like(vertices), 106000.0)
    with pytest.raises(ValueError, match="^delta_p: .* not a pressure change"):
        model.displacements_under(np.zeros_like(vertices), -1.0e5)


def test_a_depth_unit_that_misplaces_the_membrane_is_refused(tmp_path, capsys):
    sensor = edited_json(SIM_SENSOR, tmp_path / "sensor.json",
                         lambda d: d["camera"].update(depth_unit_m=d["camera"]["depth_unit_m"] / 10))
    code, out, err = tars(capsys, *estimate_args(SIM_RECORDING, tmp_path / "out", sensor=sensor))
    assert code == 2 and len(err) == 1 and out == ""
    assert err[0].startswith(f"tars estimate: error: {sensor}:") and "camera.depth_unit_m (1e-05 m)" in err[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("scale, field", [(100.0, "rim.semi_axes_m"), (3.0, "sees only")])
def test_semi_axes_far_too_large_are_refused_at_once(tmp_path, capsys, scale, field):
    sensor = edited_json(SIM_SENSOR, tmp_path / "sensor.json", lambda d: (
        d["rim"].update(semi_axes_m=[scale * a for a in d["rim"]["semi_axes_m"]]), d["rim"].pop("indices")))
    start = time.perf_counter()
    code, _, err = tars(capsys, *estimate_args(SIM_RECORDING, tmp_path / "out", sensor=sensor))
    assert code == 2 and len(err) == 1 and field in err[0] and str(sensor) in err[0]
    assert time.perf_counter() - start < 10.0  # was 30 s of solves on garbage
    assert not (tmp_path / "out").exists()


def test_the_sparse_solver_bounds_its_work_and_reports_it():
    vertices, triangles, rim = elliptic_dome(80)
    model = BubbleModel(vertices, triangles, rim, stiffness=800.0)
    forces = gaussian_press_forces(model, vertices[np.argmax(vertices[:, 2])], 5000.0, 0.01)
    observed = model.displacements_under(forces, 100.0)
    good = model.estimate(observed, 100.0, sparsity=3e-5)
    assert good.converged and 0 < good.iterations < 100
    start = time.perf_counter()
    with pytest.warns(UnconvergedSolveWarning):
        soft = model.with_parameters(stiffness=1e-12).estimate(observed, 100.0, sparsity=3e-5)
    assert not soft.converged and soft.iterations == 2000  # fem.sparse_solver.MAX_SWEEPS
    assert time.perf_counter() - start < 5.0
    with pytest.warns(UnconvergedSolveWarning):
        capped = model.estimate(observed, 100.0, sparsity=3e-5, max_iterations=3)
    assert not capped.converged and capped.iterations == 3
    assert model.estimate(observed, 100.0).converged  # the direct estimate has nothing to converge


def test_estimate_counts_and_flags_solves_stopped_at_their_bound(tmp_path, capsys):
    # E*t 10 N/m (the least a calibration may hold) with the shipped sparsity: some solves reach the
    # bound (frames 3 and 4 here); the first 6 frames of the press keep the test short.
    calibration = edited_json(SIM_CALIBRATION, tmp_path / "soft.json",
                              lambda d: d["parameters"].update(stiffness_n_per_m=10.0))
    recording = copy_recording(tmp_path / "rec")
    lines = (recording / "frames.csv").read_text().splitlines(keepends=True)
    (recording / "frames.csv").write_text("".join(lines[:7]))
    start = time.perf_counter()
    with pytest.warns(UnconvergedSolveWarning):
        code, _, err = tars(capsys, *estimate_args(recording, tmp_path / "out", calibration=calibration))
    assert time.perf_counter() - start < 20.0  # bounded: 2,000 sweeps per frame at most
    assert code == 0
    rows = read_rows(tmp_path / "out" / "estimates.csv")
    stopped = [r["frame"] for r in rows if r["converged"] == "0"]
    assert stopped and all(r["valid"] == "1" and r["fx_n"] != "" for r in rows)
    warning = [line for line in err if "sweep bound" in line]
    assert len(warning) == 1 and warning[0].startswith(f"warning: {len(stopped)} frames'")


def test_calibration_parameters_out_of_range_are_refused(tmp_path, capsys):
    calibration = edited_json(SIM_CALIBRATION, tmp_path / "cal.json",
                              lambda d: d["parameters"].update(stiffness_n_per_m=1e-12))
    code, _, err = tars(capsys, *estimate_args(SIM_RECORDING, tmp_path / "out", calibration=calibration))
    assert code == 2 and len(err) == 1
    assert f"{calibration}: parameters.stiffness_n_per_m: expected a finite number in [10, 100000] N/m" in err[0]
    assert json.loads(calibration.read_text())["parameters"]["stiffness_n_per_m"] == 1e-12
    assert not (tmp_path / "out").exists()

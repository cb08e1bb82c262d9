"""Fault class 4: files that configure a run are validated strictly, each message naming the file
and the field: the calibration JSON as strictly as the sensor description, and mesh sizes bounded."""

import json
import re
import time

import numpy as np
import pytest

from calibration.bubble import Calibration
from fault_helpers import SIM_CALIBRATION, SIM_RECORDING, SIM_SENSOR, edited_json, estimate_args, tars
from fem import elliptic_dome, icosphere
from tactile.bubble import SensorDescriptionError, load_sensor


def mount(key, value):
    return lambda d: d["force_torque_mount"].update({key: value})


@pytest.mark.parametrize("edit, field, expected", [
    (mount("sensor_from_ft_rotation", np.zeros((3, 3)).tolist()), "force_torque_mount.sensor_from_ft_rotation",
     "a proper rotation matrix"),
    (mount("sensor_from_ft_rotation", (10 * np.eye(3)).tolist()), "force_torque_mount.sensor_from_ft_rotation",
     "a proper rotation matrix"),
    (mount("force_bias_n", [0.0, float("nan"), 0.0]), "force_torque_mount.force_bias_n",
     "finite numbers of shape (3,)"),
    (mount("force_bias_n", [0.0, 0.0]), "force_torque_mount.force_bias_n", "finite numbers of shape (3,)"),
    (mount("columns", ["a", "b"]), "force_torque_mount.columns", "6 distinct column names"),
    (lambda d: d["parameters"].update(stiffness_n_per_m=1e15), "parameters.stiffness_n_per_m", "in [10, 100000] N/m"),
    (lambda d: d["parameters"].update(sparsity_m2_per_n=1e6), "parameters.sparsity_m2_per_n", "lambda * E*t at most"),
    (lambda d: d["parameters"].update(poisson="0.5"), "parameters.poisson", "a finite number in [0, 0.5]"),
    (lambda d: d.update(front_end="x"), "front_end", "a JSON object"),
    (lambda d: d["front_end"]["flow"].update(scal=0.5), "front_end.flow", "unknown field(s) ['scal']"),
    (lambda d: d["front_end"]["flow"].update(scale=7.0), "front_end.flow", "flow scale: expected a factor in [0.1, 1]"),
    (lambda d: d["front_end"]["lift"].update(window=3.5), "front_end.lift", "window: expected an integer in [0, 50]"),
    (lambda d: d["front_end"]["lift"].update(max_displacement_m=float("nan")), "front_end.lift",
     "max_displacement_m: expected a finite number in (0, 1] m"),
    (lambda d: d["config"].update(reference_frames=[-1]), "config", "reference_frames: expected one or more rows"),
    (lambda d: d["data"][0].update(rows="4:20"), "data[0].rows", "a list of integers"),
    (lambda d: d.update(sensor=None), "sensor", "a non-empty string"),
])
def test_calibration_fields_are_checked_by_name(tmp_path, edit, field, expected):
    path = edited_json(SIM_CALIBRATION, tmp_path / "cal.json", edit)
    with pytest.raises(ValueError) as caught:
        Calibration.load(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: {field}") and expected in message, message


@pytest.mark.parametrize("settings, field", [
    ({"stiffness_bounds": (5.0, 2.0e5)}, "stiffness_bounds: expected 10 <= low < high <= 100000 N/m"),
    ({"sparsity_scales_m": (0.0, 0.5)}, "sparsity_scales_m: expected values in [0, 0.1] m"),
])
def test_a_fit_is_refused_the_ranges_its_calibration_could_not_be_read_back_with(settings, field):
    """`Calibration.load` bounds stiffness and lambda * E*t: a search beyond them is refused up front,
    not after minutes of fitting that write a file no command can read."""
    from calibration.bubble import CalibrationConfig

    with pytest.raises(ValueError, match=re.escape(field)):
        CalibrationConfig(**settings)


def test_whole_numbers_written_as_floats_are_taken_as_counts(tmp_path):
    """A file's 3.0 px window and 12.0 reference check frames are accepted and used as integers
    (the reference check's frame picks and the depth windows index with them)."""
    from tactile.bubble import BubbleSensor, open_recording

    def edit(d):
        d["front_end"]["lift"].update(window=3.0, border=4.0)
        d["front_end"].setdefault("quality", {})["reference_check_frames"] = 12.0

    calibration = Calibration.load(edited_json(SIM_CALIBRATION, tmp_path / "cal.json", edit))
    config = calibration.front_end_config()
    assert [type(v) for v in (config.lift.window, config.lift.border, config.quality.reference_check_frames)] == [
        int, int, int]
    recording = open_recording(SIM_RECORDING)
    description = calibration.sensor_description(load_sensor(SIM_SENSOR))
    BubbleSensor.from_recording(recording, description, calibration.reference_rows(recording), config=config)


def test_a_bad_calibration_stops_the_command_with_one_line(tmp_path, capsys):
    path = edited_json(SIM_CALIBRATION, tmp_path / "cal.json", mount("force_bias_n", [0.0, float("nan"), 0.0]))
    code, out, err = tars(capsys, *estimate_args(SIM_RECORDING, tmp_path / "out", calibration=path))
    assert code == 2 and out == "" and len(err) == 1
    assert err[0].startswith(f"tars estimate: error: {path}: force_torque_mount.force_bias_n: expected finite")
    assert not (tmp_path / "out").exists()


def sensor_edit(section, **values):
    return lambda d: d[section].update(values)


@pytest.mark.parametrize("edit, field", [
    (sensor_edit("camera", depth_unit_m=float("nan")), "camera.depth_unit_m"),
    (sensor_edit("camera", depth_unit_m=10.0), "camera.depth_unit_m"),
    (sensor_edit("mesh", height=float("nan")), "mesh.height"),
    (sensor_edit("mesh", height=0.5), "mesh.height"),
    (sensor_edit("mesh", n_vertices=10**9), "mesh.n_vertices"),
    (sensor_edit("mesh", n_vertices=390.5), "mesh.n_vertices"),
    (sensor_edit("rim", semi_axes_m=[5.75, 4.0]), "rim.semi_axes_m"),
    (sensor_edit("rim", indices=[0, 0, 1]), "rim.indices"),
    (sensor_edit("pressure", to_pa=-100.0), "pressure.to_pa"),
    (sensor_edit("pressure", plausible_range_pa=[2e5, 5e4]), "pressure.plausible_range_pa"),
    (sensor_edit("camera", camera_from_mesh=(2 * np.eye(4)).tolist()), "camera.camera_from_mesh[:3, :3]"),
    (sensor_edit("camera", pinhole_fx_fy_cx_cy=[0.0, 100.0, 80.0, 60.0]), "camera.pinhole_fx_fy_cx_cy"),
    (lambda d: d["force_torque"].update(force_bias_n=[1.0]), "force_torque.force_bias_n"),
])
def test_sensor_description_fields_are_checked_by_name(tmp_path, edit, field):
    path = edited_json(SIM_SENSOR, tmp_path / "sensor.json", edit)
    start = time.perf_counter()
    with pytest.raises(SensorDescriptionError) as caught:
        load_sensor(path)
    assert str(caught.value).startswith(f"{path}: {field}: expected"), str(caught.value)
    assert time.perf_counter() - start < 1.0  # n_vertices 1e9 allocated 11 GB in 15 s


def test_mesh_sizes_are_bounded_where_meshes_are_made():
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"^n_vertices: expected an integer in \[20, 100000\], got 1000000000"):
        elliptic_dome(10**9)
    with pytest.raises(ValueError, match=r"^subdivisions: expected an integer in \[0, 7\]"):
        icosphere(0.05, 12)
    assert time.perf_counter() - start < 1.0


def test_a_nan_mesh_height_is_named_not_left_to_scipy(tmp_path, capsys):
    path = edited_json(SIM_SENSOR, tmp_path / "sensor.json", sensor_edit("mesh", height=float("nan")))
    code, _, err = tars(capsys, *estimate_args(SIM_RECORDING, tmp_path / "out", sensor=path))
    assert code == 2 and len(err) == 1 and f"{path}: mesh.height: expected a finite number in [0.005, 0.1] m" in err[0]
    assert "Initial guess" not in err[0]
    assert json.loads(path.read_text())["mesh"]["height"] != json.loads(path.read_text())["mesh"]["height"]  # NaN kept

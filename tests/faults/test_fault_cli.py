"""Fault class 3, last part: every `tars` command turns a failure it can foresee into one line on
stderr and a non-zero exit, never a traceback; what it refuses leaves nothing on disk."""

import json
import shutil

import pytest

pytest.importorskip("cv2")

from fault_helpers import (SIM_CALIBRATION, SIM_RECORDING, copy_recording, edited_json,  # noqa: E402
                           estimate_args, leftovers, tars)


def assert_one_line(code, out, err, expected_code, *fragments):
    assert code == expected_code and out == "" and len(err) == 1, (code, err)
    assert "Traceback" not in err[0]
    for fragment in fragments:
        assert fragment in err[0], (fragment, err[0])


def test_a_truncated_camera_model_is_named(tmp_path, capsys):
    recording = copy_recording(tmp_path / "rec")
    camera = recording / "camera.npz"
    camera.write_bytes(camera.read_bytes()[:200])
    assert_one_line(*tars(capsys, *estimate_args(recording, tmp_path / "out")), 2,
                    f"tars estimate: error: {camera}: not a readable camera model", "BadZipFile")
    assert not (tmp_path / "out").exists()


def test_a_front_end_section_of_the_wrong_type_is_named(tmp_path, capsys):
    calibration = edited_json(SIM_CALIBRATION, tmp_path / "cal.json", lambda d: d.update(front_end="x"))
    assert_one_line(*tars(capsys, *estimate_args(SIM_RECORDING, tmp_path / "out", calibration=calibration)), 2,
                    f"{calibration}: front_end: expected a JSON object, got 'x'")


def test_a_folder_where_a_file_is_wanted_is_named(tmp_path, capsys):
    (tmp_path / "sensor").mkdir()
    assert_one_line(*tars(capsys, *estimate_args(SIM_RECORDING, tmp_path / "out", sensor=tmp_path / "sensor")), 2,
                    f"{tmp_path / 'sensor'}: cannot read the sensor description (Is a directory)")
    assert_one_line(*tars(capsys, *estimate_args(tmp_path / "missing", tmp_path / "out")), 2,
                    f"{tmp_path / 'missing' / 'frames.csv'}: missing")


def test_a_dataset_without_its_sample_count_is_named(gelsight_dataset, tmp_path, capsys):
    data = tmp_path / "data"
    shutil.copytree(gelsight_dataset, data)
    meta = json.loads((data / "meta.json").read_text())
    del meta["samples"]
    (data / "meta.json").write_text(json.dumps(meta))
    assert_one_line(*tars(capsys, "evaluate", "gelsight", "--data", data), 2,
                    f"tars evaluate gelsight: error: data: {data / 'meta.json'}: samples: missing")
    assert not (data / "metrics.json").exists()


@pytest.mark.parametrize("error, code, fragments", [
    (PermissionError(13, "Permission denied", "/somewhere/estimates.csv"), 1,
     ("tars estimate: error: /somewhere/estimates.csv: Permission denied",)),
    (OSError(28, "No space left on device"), 1, ("tars estimate: error: [Errno 28] No space left on device",)),
    (KeyError("samples"), 1, ("tars estimate: unexpected error: KeyError: 'samples'", "TARS_TRACEBACK=1")),
    (MemoryError(), 1, ("tars estimate: error: out of memory",)),
    (ModuleNotFoundError("No module named 'torch'", name="torch"), 1,  # an extra imported by the work itself
     ("tars estimate: error: this command needs an optional part that is not installed", "pip install")),
    (ModuleNotFoundError("No module named 'tactile.gone'", name="tactile.gone"), 1,  # ours: a bug, not an extra
     ("tars estimate: unexpected error: ModuleNotFoundError", "TARS_TRACEBACK=1")),
])
def test_other_failures_end_with_one_line(tmp_path, capsys, monkeypatch, error, code, fragments):
    def fails(args):
        raise error

    monkeypatch.setattr("calibration.commands.run_estimate", fails)
    monkeypatch.delenv("TARS_TRACEBACK", raising=False)
    assert_one_line(*tars(capsys, *estimate_args(SIM_RECORDING, tmp_path / "out")), code, *fragments)
    assert not leftovers(tmp_path)


def test_a_numpy_broadcast_error_is_stopped_at_the_entry(gelsight_dataset, tmp_path, capsys):
    """References of another size than the images: named by the loader, not numpy's broadcast message."""
    import numpy as np

    data = tmp_path / "data"
    shutil.copytree(gelsight_dataset, data)
    np.save(data / "references.npy", np.load(data / "references.npy")[:, :120])
    assert_one_line(*tars(capsys, "evaluate", "gelsight", "--data", data), 2,
                    "images.npy (12, 240, 320, 3) and references.npy (12, 120, 320, 3)", "differ in shape")


def test_a_binary_file_where_json_is_wanted_is_named(tmp_path, capsys):
    garbage = tmp_path / "cal.json"
    garbage.write_bytes(bytes(range(128, 256)))
    assert_one_line(*tars(capsys, *estimate_args(SIM_RECORDING, tmp_path / "out", calibration=garbage)), 2,
                    f"tars estimate: error: {garbage}: not a text (JSON) file for a bubble calibration")
    assert_one_line(*tars(capsys, *estimate_args(SIM_RECORDING, tmp_path / "out", sensor=garbage)), 2,
                    f"tars estimate: error: {garbage}: not a text (JSON) file")
    assert not (tmp_path / "out").exists()

"""Fault class 2: the reference is checked, not assumed: frames in frame-number order (or an
error when the file's order disagrees with its times), a reference that already shows a press
named, and the reference frames a calibration names looked up in the recording."""

import csv

import pytest

pytest.importorskip("cv2")

from fault_helpers import (SIM_CALIBRATION, SIM_RECORDING, SIM_SENSOR, copy_recording, edited_json,  # noqa: E402
                           estimate_args, leftovers, tars)
from tactile.bubble import BubbleSensor, load_sensor, open_recording  # noqa: E402


def rewrite_csv(recording, transform):
    path = recording / "frames.csv"
    with open(path, newline="") as stream:
        rows = list(csv.reader(stream))
    header, body = rows[0], transform(rows[1:])
    with open(path, "w", newline="") as stream:
        csv.writer(stream).writerows([header, *body])


def test_a_csv_in_reverse_order_gives_the_same_estimates(tmp_path, capsys, clean_estimate):
    recording = copy_recording(tmp_path / "reversed")
    rewrite_csv(recording, lambda rows: rows[::-1])
    code, _, err = tars(capsys, *estimate_args(recording, tmp_path / "out"))
    assert code == 0 and not [line for line in err if line.startswith("warning")]
    assert (tmp_path / "out" / "estimates.csv").read_text() == (clean_estimate / "estimates.csv").read_text()


def test_frame_numbers_that_disagree_with_the_times_are_refused(tmp_path, capsys):
    recording = copy_recording(tmp_path / "rec")

    def swap_times(rows):  # frames 4 and 5 keep their places, their times are exchanged
        rows[4][1], rows[5][1] = rows[5][1], rows[4][1]
        return rows

    rewrite_csv(recording, swap_times)
    code, out, err = tars(capsys, *estimate_args(recording, tmp_path / "out"))
    assert code == 2 and out == "" and len(err) == 1
    assert err[0].startswith(f"tars estimate: error: {recording / 'frames.csv'}: t_s does not increase with the "
                             "frame number (frame 5 at 0.16 s is not after frame 4 at 0.2 s)")
    assert not (tmp_path / "out").exists()


def test_a_trimmed_recording_lacks_the_calibrations_reference(tmp_path, capsys):
    recording = copy_recording(tmp_path / "trimmed")
    rewrite_csv(recording, lambda rows: rows[10:])  # frames 10-19, all in or after the press
    code, out, err = tars(capsys, *estimate_args(recording, tmp_path / "out"))
    assert code == 2 and out == "" and len(err) == 1
    assert (f"{SIM_CALIBRATION}: reference_frames: the calibration's reference frame(s) [0] are not in {recording} "
            "(frames 10-19)") in err[0]
    assert not (tmp_path / "out").exists()


def test_a_reference_that_shows_a_press_is_refused_naming_the_frame(tmp_path, capsys):
    def pressed_reference(data):
        data["config"]["reference_frames"] = [10]
        for entry in data["data"]:
            entry["reference_frames"] = [10]

    calibration = edited_json(SIM_CALIBRATION, tmp_path / "pressed.json", pressed_reference)
    code, out, err = tars(capsys, *estimate_args(SIM_RECORDING, tmp_path / "out", calibration=calibration))
    assert code == 2 and out == "" and len(err) == 1
    assert f"reference_frames: reference frame(s) [10] (rows [10]) of {SIM_RECORDING} already show a press" in err[0]
    assert "mm nearer the camera than in frame" in err[0]
    assert not (tmp_path / "out").exists() and not leftovers(tmp_path)


def test_the_library_checks_the_reference_of_a_recording_too():
    description = load_sensor(SIM_SENSOR)
    recording = open_recording(SIM_RECORDING)
    with pytest.raises(ValueError, match=r"reference frame\(s\) \[9\] .* already show a press"):
        BubbleSensor.from_recording(recording, description, (9,))
    BubbleSensor.from_recording(recording, description, (0, 1))  # contact-free: accepted

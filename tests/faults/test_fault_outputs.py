"""Fault class 3: nothing shipped or finished is ever destroyed. No default output into the
package's data/, training data validated before training, a diverging run stops and writes
nothing, checkpoints verified on load, unwritable outputs refused before the work, an output
folder replaced as one set, and Ctrl-C / SIGTERM leave the earlier set or nothing."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from fault_helpers import DATA, ROOT, SIM_RECORDING, SIM_SENSOR, estimate_args, leftovers, snapshot, tars

TRAIN = ("train", "gelsight", "--epochs", 1, "--threads", 1)
TRAIN_SET = {"wrench_cnn.pt", "adjustment.json", "training_curve.png"}


@pytest.fixture(scope="module")
def trained(gelsight_dataset, tmp_path_factory):
    """A folder of one complete `tars train gelsight` run (checkpoint, adjustment, curve)."""
    from calibration.gelsight_commands import add_train_arguments, run_train
    import argparse

    out = tmp_path_factory.mktemp("trained") / "model"
    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    run_train(parser.parse_args(["--data", str(gelsight_dataset), "--out", str(out), "--epochs", "1",
                                 "--threads", "1"]))
    return out


def test_train_gelsight_writes_under_out_by_default_never_into_data(gelsight_dataset, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    before = snapshot(DATA / "gelsight")
    code, out, err = tars(capsys, *TRAIN, "--data", gelsight_dataset)
    assert code == 0, err
    assert set(snapshot(tmp_path / "out" / "gelsight")) == TRAIN_SET
    assert f"wrote {Path('out/gelsight/wrench_cnn.pt')}" in out
    assert snapshot(DATA / "gelsight") == before


def broken_copy(source: Path, destination: Path, edit) -> Path:
    shutil.copytree(source, destination)
    edit(destination)
    return destination


def nan_label(directory):
    wrenches = np.load(directory / "wrenches.npy")
    wrenches[3, 2] = np.nan
    np.save(directory / "wrenches.npy", wrenches)


def float_images(directory):
    np.save(directory / "images.npy", np.load(directory / "images.npy").astype(np.float64) / 255.0)


def no_samples(directory):
    meta = json.loads((directory / "meta.json").read_text())
    del meta["samples"]
    (directory / "meta.json").write_text(json.dumps(meta))


@pytest.mark.parametrize("edit, message", [
    (nan_label, "wrenches.npy: sample 3 has a NaN or inf label"),
    (float_images, "images.npy: expected uint8 RGB images (grey levels 0-255), got float64 (an image scaled to "
                   "[0, 1]?)"),
    (no_samples, "meta.json: samples: missing"),
])
def test_bad_training_data_is_refused_before_training(gelsight_dataset, tmp_path, capsys, edit, message):
    data = broken_copy(gelsight_dataset, tmp_path / "data", edit)
    code, out, err = tars(capsys, *TRAIN, "--data", data, "--out", tmp_path / "model")
    assert code == 2 and out == "" and len(err) == 1
    assert err[0].startswith("tars train gelsight: error: data: ") and message in err[0]
    assert not (tmp_path / "model").exists() and not leftovers(tmp_path)


def test_a_diverging_run_stops_and_leaves_the_earlier_set(gelsight_dataset, trained, tmp_path, capsys):
    out = tmp_path / "model"
    shutil.copytree(trained, out)
    earlier = snapshot(out)
    code, _, err = tars(capsys, *TRAIN, "--data", gelsight_dataset, "--out", out, "--learning-rate", 1e30)
    assert code == 2 and len(err) == 1
    assert err[0].startswith("tars train gelsight: error: training diverged: the ") and "nothing was written" in err[0]
    assert snapshot(out) == earlier and not leftovers(tmp_path)
    # --limit 8 leaves one training sample (seven are held out): refused, not trained to NaN weights.
    code, _, err = tars(capsys, *TRAIN, "--data", gelsight_dataset, "--out", out, "--limit", 8)
    assert code == 2 and len(err) == 1 and "8 samples leave 1 for training after the 7 held out" in err[0]
    assert snapshot(out) == earlier


def test_checkpoints_are_verified_on_load(trained, gelsight_dataset, tmp_path, capsys):
    from tactile.gelsight.network import load_checkpoint

    payload = torch.load(trained / "wrench_cnn.pt", weights_only=True)
    assert len(payload["checksum"]) == 64
    name = next(k for k, v in payload["state_dict"].items() if v.is_floating_point() and v.numel() > 10)
    payload["state_dict"][name].view(-1)[5] += 1e-3  # one weight changed after writing
    torch.save(payload, tmp_path / "changed.pt")
    data = tmp_path / "data"
    shutil.copytree(gelsight_dataset, data)
    code, _, err = tars(capsys, "evaluate", "gelsight", "--data", data, "--checkpoint", tmp_path / "changed.pt",
                        "--adjustment", trained / "adjustment.json")
    assert code == 2 and len(err) == 1 and "changed.pt' fails its checksum" in err[0]
    assert not (data / "metrics.json").exists()
    del payload["checksum"]
    payload["state_dict"][name].view(-1)[0] = float("nan")  # an old-style file (no checksum) with NaN weights
    torch.save(payload, tmp_path / "nan.pt")
    with pytest.raises(ValueError, match=f"has NaN or inf in its weights \\('{name}'\\)"):
        load_checkpoint(tmp_path / "nan.pt")
    old_style = torch.load(trained / "wrench_cnn.pt", weights_only=True)
    del old_style["checksum"]  # as the files written before checksums were
    torch.save(old_style, tmp_path / "old.pt")
    load_checkpoint(tmp_path / "old.pt")
    load_checkpoint(DATA / "gelsight" / "wrench_cnn.pt")  # the shipped checkpoint passes its checks


def refuse_work(monkeypatch, target):
    def work(*args, **kwargs):
        raise AssertionError("the work started before the output path was checked")

    monkeypatch.setattr(target, work)


def test_outputs_that_cannot_be_written_are_refused_before_the_work(tmp_path, capsys, monkeypatch, gelsight_dataset):
    refuse_work(monkeypatch, "calibration.bubble.calibrate")
    refuse_work(monkeypatch, "calibration.bubble_estimates.estimate_recording")
    refuse_work(monkeypatch, "tactile.gelsight.dataset.load")
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "a_folder").mkdir()
    calibrate = ("calibrate", SIM_RECORDING, "--sensor", SIM_SENSOR, "--frames", "4:20:4")
    cases = [
        ((*calibrate, "--out", tmp_path / "a_folder"), "--out {}: is a folder; expected the path of a file",
         tmp_path / "a_folder"),
        ((*calibrate, "--out", tmp_path / "a_file" / "cal.json"), "--out {}: cannot be created, {} is a file",
         tmp_path / "a_file" / "cal.json"),
        (estimate_args(SIM_RECORDING, tmp_path / "a_file"), "--out {}: is a file; expected an output folder",
         tmp_path / "a_file"),
        ((*TRAIN, "--data", gelsight_dataset, "--out", tmp_path / "a_file"), "--out {}: is a file",
         tmp_path / "a_file"),
    ]
    for argv, message, path in cases:
        code, out, err = tars(capsys, *argv)
        assert code == 2 and out == "" and len(err) == 1, (argv, err)
        assert message.format(path, tmp_path / "a_file") in err[0], err[0]
    assert (tmp_path / "a_file").read_text() == "x" and not any((tmp_path / "a_folder").iterdir())
    monkeypatch.chdir(tmp_path / "a_folder")  # swapping the working directory away would strand the process
    code, _, err = tars(capsys, *estimate_args(SIM_RECORDING, "."))
    assert code == 2 and len(err) == 1 and "--out .: is the working directory or holds it" in err[0]
    assert not any((tmp_path / "a_folder").iterdir())


@pytest.fixture()
def earlier_estimate(tmp_path, clean_estimate):
    """An output folder holding one complete earlier `tars estimate` run."""
    return Path(shutil.copytree(clean_estimate, tmp_path / "out"))


def test_a_rerun_replaces_the_earlier_set_whole_and_keeps_other_files(earlier_estimate, tmp_path, capsys):
    out = earlier_estimate
    (out / "pressure_999.png").write_bytes(b"from a run of another recording")
    (out / "notes.txt").write_text("mine")
    assert tars(capsys, *estimate_args(SIM_RECORDING, out))[0] == 0
    assert not (out / "pressure_999.png").exists()  # the earlier run's set is gone whole
    assert (out / "notes.txt").read_text() == "mine"  # a file the command did not write is kept
    assert {"estimates.csv", "force_vs_time.png"} <= set(snapshot(out)) and not leftovers(tmp_path)
    (out / "a_folder").mkdir()
    code, _, err = tars(capsys, *estimate_args(SIM_RECORDING, out))
    assert code == 2 and len(err) == 1 and f"--out {out}: holds folders this command did not write (a_folder)" in err[0]


@pytest.mark.parametrize("how", ["SIGINT", "SIGTERM"])
def test_an_interrupted_rerun_leaves_the_earlier_set(earlier_estimate, tmp_path, capsys, monkeypatch, how):
    import calibration.plots

    out = earlier_estimate
    earlier = snapshot(out)
    real = calibration.plots.pressure_map

    def interrupted(table, row, path):
        real(table, row, path)  # the staged set is half written when the signal comes
        if how == "SIGINT":
            raise KeyboardInterrupt
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises before this ends

    monkeypatch.setattr(calibration.plots, "pressure_map", interrupted)
    code, out_text, err = tars(capsys, *estimate_args(SIM_RECORDING, out))
    assert code == 128 + getattr(signal, how)
    assert err == [f"tars estimate: interrupted by {how}; nothing half-written is left (outputs are written whole "
                   "or not at all)"]
    assert snapshot(out) == earlier and not leftovers(tmp_path)
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL  # tars restored the handler


@pytest.mark.parametrize("how", ["SIGINT", "SIGTERM"])
def test_a_signal_to_a_real_process_ends_with_one_line(gelsight_dataset, tmp_path, how):
    """A real `tars simulate gelsight` re-run over an earlier dataset, stopped mid-way."""
    out = tmp_path / "data"
    shutil.copytree(gelsight_dataset, out)
    earlier = snapshot(out)
    process = subprocess.Popen([sys.executable, "-m", "policy.cli", "simulate", "gelsight", "--samples", "400",
                                "--seed", "1", "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True,
                               # as from a terminal, also when this run inherited SIGINT ignored (a
                               # background shell's children do)
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    started = process.stderr.readline()  # the progress bar's first line: the presses are under way
    assert started.startswith("presses:"), started
    time.sleep(0.5)
    process.send_signal(getattr(signal, how))
    _, rest = process.communicate(timeout=60)
    assert process.returncode == 128 + getattr(signal, how), rest
    lines = [line for line in rest.splitlines() if line.strip() and "%|" not in line]
    assert lines == [f"tars simulate gelsight: interrupted by {how}; nothing half-written is left (outputs are "
                     "written whole or not at all)"]
    assert snapshot(out) == earlier and not leftovers(tmp_path)

"""Every file a ``tars`` command writes has the mode a plain ``open()`` gives under the umask.

The umask 0o027 tells the right mode (0640) apart from ``mkstemp``'s owner-only 0600 and from
a hard-coded 0644; folders must be 0750.
"""

import json
import os
import stat
from pathlib import Path

import pytest

from policy.cli import main

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data"
UMASK = 0o027


@pytest.fixture()
def umask():
    previous = os.umask(UMASK)
    yield
    os.umask(previous)


def modes_under(directory: Path) -> dict:
    """Path (relative) -> permission bits, for everything under ``directory``."""
    return {str(p.relative_to(directory)): stat.S_IMODE(p.stat().st_mode) for p in directory.rglob("*")}


def assert_plain_modes(directory: Path) -> None:
    found = modes_under(directory)
    assert found, f"nothing written under {directory}"
    wrong = {name: oct(mode) for name, mode in found.items()
             if mode != ((0o777 if (directory / name).is_dir() else 0o666) & ~UMASK)}
    assert not wrong, wrong
    assert not [name for name in found if Path(name).name.startswith(".")], "temporary files left behind"


def run(*argv) -> None:
    assert main([str(a) for a in argv]) == 0


def test_gelsight_commands_write_plain_modes(tmp_path, umask):
    data, model = tmp_path / "data", tmp_path / "model"
    run("simulate", "gelsight", "--samples", 12, "--seed", 5, "--out", data)
    run("train", "gelsight", "--data", data, "--out", model, "--epochs", 1, "--threads", 1)
    run("evaluate", "gelsight", "--data", data, "--checkpoint", model / "wrench_cnn.pt",
        "--adjustment", model / "adjustment.json")
    assert (data / "metrics.json").is_file() and (model / "training_curve.png").is_file()
    assert_plain_modes(tmp_path)


def test_bubble_commands_write_plain_modes(tmp_path, umask):
    recording = DATA / "recordings" / "sim-sphere-1"
    sensor = DATA / "sensors" / "sim-bubble.json"
    run("simulate", "bubble", "--out", tmp_path / "sim", "--presses", 1, "--indenters", "sphere",
        "--width", 40, "--height", 30, "--frame-every", 100)
    run("calibrate", recording, "--sensor", sensor, "--out", tmp_path / "cal" / "calibration.json",
        "--frames", "4:20:4", "--flow-scale", 1, "--stiffness-steps", 2, "--poisson-grid", 0.5,
        "--sparsity-scales-m", 0, "--refine-steps", 0, "--min-frames", 2, "--min-contact-frames", 2,
        "--lift-window", 2)
    written = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    assert written["front_end"]["lift"]["window"] == 2 and written["front_end"]["flow"]["scale"] == 1
    run("estimate", recording, "--sensor", sensor, "--calibration", DATA / "calibrations" / "sim-bubble.json",
        "--out", tmp_path / "estimate")
    assert (tmp_path / "sim" / "sim-sphere-0" / "frames.csv").is_file()
    assert (tmp_path / "estimate" / "force_vs_time.png").is_file()
    assert_plain_modes(tmp_path)


def test_render_writes_plain_modes(tmp_path, umask):
    pytest.importorskip("mujoco")
    run("render", "--task", "Lift", "--seed", 0, "--out", tmp_path, "--frames", 2, "--width", 16, "--height", 16)
    assert_plain_modes(tmp_path)

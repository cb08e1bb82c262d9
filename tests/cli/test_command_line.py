"""Recorded commands name ``tars``, however the command line was started."""

import sys
from pathlib import Path

from tactile.commands import command_line

ROOT = Path(__file__).resolve().parents[2]


def test_a_recorded_command_names_tars_not_the_machine_path(monkeypatch):
    for program in (str(ROOT / "policy" / "cli.py"), "/usr/local/bin/tars", ".venv/bin/tars"):
        monkeypatch.setattr(sys, "argv", [program, "calibrate", "rec one", "--out", "c.json"])
        assert command_line() == "tars calibrate 'rec one' --out c.json"
    monkeypatch.setattr(sys, "argv", ["bench/some_script.py", "--seed", "3"])
    assert command_line() == "bench/some_script.py --seed 3"  # another program keeps its own name

"""Shared pieces of the fault suite: running ``tars`` in-process, and what is left on disk."""

from __future__ import annotations

import csv
import hashlib
import json
import shutil
from pathlib import Path

from policy.cli import main

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data"
SIM_SENSOR = DATA / "sensors" / "sim-bubble.json"
SIM_CALIBRATION = DATA / "calibrations" / "sim-bubble.json"
SIM_RECORDING = DATA / "recordings" / "sim-sphere-1"  # 20 frames of 160 x 120, a press with F/T truth


def tars(capsys, *argv):
    """Run ``tars argv`` in this process: ``(exit code, stdout, stderr lines)`` (progress bars
    dropped from stderr)."""
    capsys.readouterr()
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip() and "%|" not in line]
    return code, captured.out, lines


def estimate_args(recording, out, sensor=SIM_SENSOR, calibration=SIM_CALIBRATION):
    return ["estimate", recording, "--sensor", sensor, "--calibration", calibration, "--out", out]


def snapshot(directory: Path) -> dict:
    """Relative path -> SHA-256 of every file under ``directory`` ("<dir>" for folders); {} if absent."""
    directory = Path(directory)
    if not directory.exists():
        return {}
    return {str(p.relative_to(directory)): ("<dir>" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest())
            for p in sorted(directory.rglob("*"))}


def leftovers(directory: Path) -> list[str]:
    """Hidden temporary files or folders (``.name.<hex>.tmp...``) anywhere under ``directory``."""
    return sorted(str(p.relative_to(directory)) for p in Path(directory).rglob(".*") if ".tmp" in p.name)


def copy_recording(destination: Path, source: Path = SIM_RECORDING) -> Path:
    shutil.copytree(source, destination)
    return destination


def read_rows(path: Path) -> list[dict]:
    with open(path, newline="") as stream:
        return list(csv.DictReader(stream))


def edited_json(source: Path, destination: Path, edit) -> Path:
    """Copy a JSON file with ``edit(data)`` applied (in place on the parsed dict)."""
    data = json.loads(Path(source).read_text())
    edit(data)
    destination.write_text(json.dumps(data))
    return destination


def force_rmse(rows: list[dict]):
    """(3,) per-axis and the vector RMSE of fx/fy/fz against gt_* over CSV rows, N."""
    import numpy as np

    error = np.array([[float(r[c]) - float(r["gt_" + c]) for c in ("fx_n", "fy_n", "fz_n")] for r in rows])
    return np.sqrt(np.mean(error ** 2, axis=0)), float(np.sqrt(np.mean(np.sum(error ** 2, axis=1))))

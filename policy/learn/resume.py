"""What every resumable training run checks before it continues from its checkpoint, and whether
two runs read the same teacher (a cached table cell, an aggregated DAgger run)."""

from __future__ import annotations

import hashlib
import zipfile
from pathlib import Path

from tactile.files import portable_path


def check_only_steps_changed(stored: dict, given: dict, steps: str = "steps") -> None:
    """Raise ``ValueError`` naming the settings other than ``steps`` (the name of the run's length)
    in which ``given`` differs from ``stored`` (both ``dataclasses.asdict`` of the same config class)."""
    changed = sorted(k for k in given if k != steps and given[k] != stored.get(k))
    if changed:
        raise ValueError(f"resume: settings {changed} differ from the checkpoint's; only {steps} may change")


def same_source(stored, given) -> bool:
    """Whether a checkpoint's teacher or VTA ``stored`` is ``given``: the same name (e.g.
    "scripted", or None for no VTA), or paths to the same existing folder however spelt
    (relative or absolute)."""
    if stored == given:
        return True
    if stored is None or given is None:
        return False
    stored, given = Path(stored), Path(given)
    return stored.exists() and given.exists() and stored.resolve() == given.resolve()


def teacher_weights(path: str) -> Path | None:
    """The teacher's weights file (None for the scripted controller)."""
    if path == "scripted":
        return None
    return Path(path) / "teacher.zip" if Path(path).is_dir() or not Path(path).suffix else Path(path)


def weights_digest(archive: Path) -> str:
    """16 hex digits of the SHA-256 of the networks' parameters in a stable-baselines3 archive
    (its ``policy.pth`` member), so that what else the archive holds (settings, optimisers,
    a replay's settings) does not change a teacher's identity."""
    try:
        with zipfile.ZipFile(archive) as contents:
            weights = contents.read("policy.pth")
    except (zipfile.BadZipFile, KeyError) as error:
        raise ValueError(f"teacher: expected a stable-baselines3 archive holding policy.pth at "
                         f"{portable_path(archive)}, got {error}") from error
    return hashlib.sha256(weights).hexdigest()[:16]


def same_teacher(stored, given) -> bool:
    """Whether teacher ``stored`` is teacher ``given``: `same_source`, or two stable-baselines3
    archives holding the same weights (`weights_digest`), wherever each lies."""
    if same_source(stored, given):
        return True
    archives = [teacher_weights(teacher) if teacher is not None else None for teacher in (stored, given)]
    if not all(archive is not None and archive.is_file() for archive in archives):
        return False
    return weights_digest(archives[0]) == weights_digest(archives[1])

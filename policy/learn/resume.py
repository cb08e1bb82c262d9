"""What every resumable training run checks before it continues from its checkpoint."""

from __future__ import annotations

from pathlib import Path


def check_only_steps_changed(stored: dict, given: dict) -> None:
    """Raise ``ValueError`` naming the settings other than ``steps`` in which ``given`` differs
    from ``stored`` (both ``dataclasses.asdict`` of the same config class)."""
    changed = sorted(k for k in given if k != "steps" and given[k] != stored.get(k))
    if changed:
        raise ValueError(f"resume: settings {changed} differ from the checkpoint's; only steps may change")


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

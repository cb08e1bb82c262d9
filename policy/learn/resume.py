"""What every resumable training run checks before it continues from its checkpoint."""

from __future__ import annotations


def check_only_steps_changed(stored: dict, given: dict) -> None:
    """Raise ``ValueError`` naming the settings other than ``steps`` in which ``given`` differs
    from ``stored`` (both ``dataclasses.asdict`` of the same config class)."""
    changed = sorted(k for k in given if k != "steps" and given[k] != stored.get(k))
    if changed:
        raise ValueError(f"resume: settings {changed} differ from the checkpoint's; only steps may change")

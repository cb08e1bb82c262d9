"""The shipped SAC teachers (each task's ``teacher``, and the further ``teacher-*`` folders such as
PickPlace's recovery teacher): each loads, gives its stored action for its stored state, and
solves at least 9 of 10 fixed-seed episodes of its task in state mode."""

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("mujoco")

from policy.envs import TASKS  # noqa: E402
from policy.policies import TeacherPolicy  # noqa: E402
from policy.rollout import PolicySpec, collect  # noqa: E402

POLICIES = Path(__file__).resolve().parents[2] / "data" / "policies"


TEACHERS = [f"{task}/teacher" for task in sorted(TASKS)] + sorted(
    str(p.parent.relative_to(POLICIES)) for p in POLICIES.glob("*/teacher-*/teacher.zip"))


def teacher_dir(relative: str) -> tuple[str, Path]:
    directory = POLICIES / relative
    if not (directory / "teacher.zip").is_file():
        pytest.skip(f"no shipped teacher yet ({directory} has no teacher.zip)")
    return relative.split("/")[0], directory


@pytest.mark.parametrize("relative", TEACHERS)
def test_shipped_teacher_gives_its_reference_action(relative):
    task, directory = teacher_dir(relative)
    reference = json.loads((directory / "reference.json").read_text())
    teacher = TeacherPolicy(directory)
    action = teacher({"state": np.array(reference["state"])})
    np.testing.assert_allclose(action, reference["action"], atol=1e-5)
    config = json.loads((directory / "config.json").read_text())
    assert config["task"] == task and config["command"].startswith("tars train teacher")
    for name in ("training.csv", "learning_curve.png", "evaluation.json"):
        assert (directory / name).is_file(), name


@pytest.mark.parametrize("relative", TEACHERS)
def test_shipped_teacher_solves_its_task(relative):
    task, directory = teacher_dir(relative)
    episodes = collect(task, PolicySpec(str(directory)), range(100, 110), progress=False)
    assert sum(e.success for e in episodes) >= 9, [e.seed for e in episodes if not e.success]

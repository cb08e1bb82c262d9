"""One policy type for every controller: the scripted experts, the SAC teachers, the students.

A policy is any callable ``policy(observation) -> action`` on one environment's observation
dict (an (ACTION_DIM,) float array in [-1, 1]); one that keeps state across steps also has
``reset()``, which the collector calls at the start of every episode. Teachers read only
``observation["state"]``; students read only the cloud and proprioception.

`load_policy` turns a command-line name into a policy: ``scripted`` (the task's scripted
controller), the path of a teacher folder (``teacher.zip`` inside) or zip file, or a student
folder (``student.pt`` inside, `policy.student.student`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Protocol

import numpy as np


class Policy(Protocol):
    def __call__(self, observation: dict) -> np.ndarray: ...


class ScriptedPolicy:
    """A task's scripted controller (`policy.envs.scripted`) as a policy."""

    name = "scripted"

    def __init__(self, env):
        from policy.envs import scripted_policy

        self._controller = scripted_policy(env)

    def __call__(self, observation: dict) -> np.ndarray:
        return np.asarray(self._controller(observation), dtype=np.float64)


class TeacherPolicy:
    """A trained SAC teacher on the privileged state.

    Args:
        path: the teacher's ``teacher.zip`` (stable-baselines3 SAC) or the folder holding it.
        deterministic: act with the mean of the squashed Gaussian (the default), else sample.
    """

    def __init__(self, path, deterministic: bool = True):
        from stable_baselines3 import SAC

        path = Path(path)
        file = path / "teacher.zip" if path.is_dir() else path
        if not file.is_file():
            raise ValueError(f"policy: no teacher checkpoint at {str(file)!r}")
        try:
            self.model = SAC.load(file, device="cpu")
        except Exception as error:  # SB3 raises many types for a damaged or foreign zip
            raise ValueError(f"policy: {str(file)!r} is not a readable SAC teacher ({error})") from error
        self.name = str(path)
        self.deterministic = deterministic
        self.features = _teacher_features_name(file.parent / "config.json")

    def __call__(self, observation: dict) -> np.ndarray:
        from policy.learn.features import teacher_features

        action, _ = self.model.predict(teacher_features(observation["state"], self.features),
                                       deterministic=self.deterministic)
        return action.astype(np.float64)


def _teacher_features_name(config_file: Path) -> str:
    """The features a teacher reads, from the ``config.json`` beside its weights (``state`` for
    teachers saved before there was a choice, or without a config)."""
    try:
        return json.loads(config_file.read_text())["config"].get("features", "state")
    except (OSError, ValueError, KeyError, TypeError):
        return "state"


def load_policy(name: str, env, deterministic: bool = True):
    """``"scripted"``, a teacher path or a student folder -> a policy for ``env`` (a
    `policy.envs` task; a student needs it in full mode with its cloud)."""
    from policy.student.student import StudentPolicy, is_student_folder

    if name == "scripted":
        return ScriptedPolicy(env)
    if is_student_folder(name):
        return StudentPolicy(name, deterministic=deterministic)
    return TeacherPolicy(name, deterministic=deterministic)

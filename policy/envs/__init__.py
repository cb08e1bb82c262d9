"""The TARS manipulation world in MuJoCo: UR5, tactile gripper, depth-camera clouds, four tasks.

Importing this package registers ``tars/Lift-v0``, ``tars/PickPlace-v0``,
``tars/PullDrawer-v0`` and ``tars/OpenDoor-v0`` with gymnasium (without importing MuJoCo:
the environments are built on ``gymnasium.make``), each with its time limit (``TASKS``,
steps) as ``max_episode_steps`` and as the env's ``horizon`` (the reward pays a success for
the steps left of it). ``scripted_policy(env)`` returns a task's scripted controller.
"""

import importlib

import gymnasium

TASKS = {"Lift": ("LiftEnv", 120), "PickPlace": ("PickPlaceEnv", 250),
         "PullDrawer": ("PullDrawerEnv", 150), "OpenDoor": ("OpenDoorEnv", 150)}
# Each task's world version: raise it with any change to the task's world (scene, physics,
# control, reward, success, observations). The paper's table cells carry it in their keys
# (`policy.experiments.cells`), so results from an older world are never read back as current.
WORLD_VERSIONS = {"Lift": 1, "PickPlace": 1, "PullDrawer": 1, "OpenDoor": 1}


def env_id(task: str) -> str:
    """The gymnasium id of ``task`` (a key of ``TASKS``)."""
    if task not in TASKS:
        raise ValueError(f"task: expected one of {sorted(TASKS)}, got {task!r}")
    return f"tars/{task}-v0"


for _task, (_cls, _steps) in TASKS.items():
    if env_id(_task) not in gymnasium.registry:
        gymnasium.register(env_id(_task), entry_point=f"policy.envs.tasks:{_cls}", max_episode_steps=_steps,
                           kwargs={"horizon": _steps})


def __getattr__(name):
    if name == "scripted_policy":
        return importlib.import_module("policy.envs.scripted").scripted_policy
    raise AttributeError(f"module 'policy.envs' has no attribute {name!r}")

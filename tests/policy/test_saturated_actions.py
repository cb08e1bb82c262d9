"""Saturated and random actions cannot break the physics.

Every task is driven for thousands of steps: actions held at +-1 (every combination of signs
of the four motion entries, gripper open and closed) from the start pose and, gripper closed,
from a scripted grasp (pressing, twisting and pulling whatever is held against whatever stops
it); random sign combinations held for random durations; and uniform random actions.
Throughout:

- pressing: the pads' normal force averaged over any 10 steps (0.2 s) stays below
  ``PRESS_LIMIT``, four times the 15 N grip force: the grip plus what the arm presses with
  through its bounded lead (15-25 kN/m times 1 mm), with margin;
- impacts: no single step's pad force exceeds ``IMPACT_LIMIT`` (the arm, about 5 kg at the
  TCP, meeting a fixture edge at up to 0.5 m/s stops within a millimetre of gel);
- the finger joints stay inside their range and the arm joints inside theirs;
- no part of the gripper sinks more than ``MAX_PENETRATION`` into anything (MuJoCo contact
  distances).

Before the lead, the braking and the stiff gripper contacts, 40 steps of saturated actions
pressed the pads with 100-5000 N, pushed the fingers out of their range and put a finger
42 mm inside the cabinet top.
"""

import itertools

import gymnasium as gym
import numpy as np
import pytest

from policy.envs import TASKS, env_id, scripted_policy
from policy.envs.base import CONTACT_FORCE, STATE
from policy.envs.robot import FINGERS, FLANGE, JOINTS, PADS, RobotConfig

GRIP_FORCE = RobotConfig().grip_force
PRESS_LIMIT = 4.0 * GRIP_FORCE  # N, 10-step mean
IMPACT_LIMIT = 20.0 * GRIP_FORCE  # N, any step
MAX_PENETRATION = 0.003  # m
PRESS_WINDOW = 10  # steps
SATURATED_STEPS = 100  # per constant action from the start pose
GRASPED_STEPS = 50  # per constant action from a grasp
SEGMENT_STEPS = 1500  # random sign combinations, each held 5-40 steps
RANDOM_STEPS = 1500  # uniform random actions
SATURATED = [np.array([*signs, grip]) for signs in itertools.product((-1.0, 1.0), repeat=4) for grip in (-1.0, 1.0)]


class PhysicsRecord:
    """Extremes seen while driving one environment: pad force (N, the largest single step and
    the largest ``PRESS_WINDOW``-step mean), finger joints (m), how far an arm joint went past
    its range (rad), and the deepest penetration (m) of a gripper geom into any other geom."""

    def __init__(self, env):
        self.task = env.unwrapped
        model = self.task.model
        gripper = [model.body(name).id for name in (FLANGE,) + FINGERS + PADS]
        self._gripper_geom = np.isin(model.geom_bodyid, gripper)
        self._arm_range = model.jnt_range[[model.joint(name).id for name in JOINTS]]
        self.impact = 0.0
        self.press = 0.0
        self.finger = [np.inf, -np.inf]
        self.arm_outside = 0.0
        self.penetration = 0.0
        self.steps = 0
        self._forces = []

    def start(self) -> None:
        """A new drive: the force window starts empty."""
        self._forces = []

    def update(self) -> None:
        task, data = self.task, self.task.data
        force = float(task.pad_forces().max())
        self._forces = (self._forces + [force])[-PRESS_WINDOW:]
        self.impact = max(self.impact, force)
        if len(self._forces) == PRESS_WINDOW:
            self.press = max(self.press, float(np.mean(self._forces)))
        fingers = data.qpos[task._finger_qpos]
        self.finger = [min(self.finger[0], fingers.min()), max(self.finger[1], fingers.max())]
        q = data.qpos[task._arm_qpos]
        self.arm_outside = max(self.arm_outside, float(np.max(np.maximum(self._arm_range[:, 0] - q,
                                                                         q - self._arm_range[:, 1]))))
        if data.ncon:
            gripper = self._gripper_geom[data.contact.geom.reshape(-1, 2)]
            between = gripper[:, 0] != gripper[:, 1]  # a gripper geom against anything else
            if np.any(between):
                self.penetration = max(self.penetration, float(-data.contact.dist[between].min()))
        self.steps += 1


def drive(env, actions, record: PhysicsRecord) -> None:
    """Step through ``actions`` ((5,) each) from the current state, recording; episode ends are
    ignored (the bare env keeps going past a success)."""
    record.start()
    for action in actions:
        env.step(action)
        record.update()


def grasp(env, seed: int) -> None:
    """Reset with ``seed`` and run the scripted controller until both pads hold the object or
    handle."""
    policy = scripted_policy(env)
    obs, _ = env.reset(seed=seed)
    for _ in range(200):
        if np.all(obs["state"][STATE["pad_force"]] > CONTACT_FORCE):
            return
        obs, *_ = env.step(policy(obs))
    raise AssertionError("the scripted controller did not grasp")


def random_segments(rng, steps: int) -> list:
    """Random sign combinations (5,), each repeated for 5-40 steps, ``steps`` actions in all."""
    actions = []
    while len(actions) < steps:
        actions += [rng.choice([-1.0, 1.0], size=5)] * int(rng.integers(5, 41))
    return actions[:steps]


@pytest.fixture(scope="module", params=sorted(TASKS))
def record(request):
    env = gym.make(env_id(request.param), obs_mode="state").unwrapped  # no time limit
    record = PhysicsRecord(env)
    for i, action in enumerate(SATURATED):
        env.reset(seed=i)
        drive(env, [action] * SATURATED_STEPS, record)
    for i, action in enumerate(SATURATED[1::2]):  # gripper closed
        grasp(env, seed=100 + i)
        drive(env, [action] * GRASPED_STEPS, record)
    rng = np.random.default_rng(0)
    env.reset(seed=200)
    drive(env, random_segments(rng, SEGMENT_STEPS), record)
    env.reset(seed=201)
    drive(env, rng.uniform(-1.0, 1.0, size=(RANDOM_STEPS, 5)), record)
    return record


def test_thousands_of_steps_are_driven(record):
    assert record.steps == len(SATURATED) * SATURATED_STEPS + 16 * GRASPED_STEPS + SEGMENT_STEPS + RANDOM_STEPS


def test_pad_forces_stay_bounded(record):
    assert record.press <= PRESS_LIMIT
    assert record.impact <= IMPACT_LIMIT


def test_finger_and_arm_joints_stay_in_range(record):
    low, high = RobotConfig().finger_range
    assert low <= record.finger[0] and record.finger[1] <= high
    assert record.arm_outside <= 1e-3  # rad


def test_no_part_of_the_gripper_sinks_into_anything(record):
    assert record.penetration <= MAX_PENETRATION

"""Scripted controllers on the privileged state: the proof that each task is solvable with
this robot and these pads, and a test oracle (not the teacher).

Every controller is stateless: it reads the phase off the observation (where the TCP is
relative to the grasp point, whether both pads feel the object), so it recovers from a slip
by approaching again. Phases: hover above the grasp point with the gripper open and its yaw
aligned to the object's ``x`` axis (mod pi; a handle's post at any fixture yaw), descend,
close until both pads are in contact, then do the task (lift; carry and lower onto the goal,
open and rise; pull along the handle's axis). Handles are approached from above the fixtures' tops
(``HANDLE_HOVER``), as a turned cabinet or door may stand between the home pose and its handle.
"""

from __future__ import annotations

from typing import Callable

import mujoco
import numpy as np

from policy.envs.base import CONTACT_FORCE, STATE
from policy.envs.control import ACTION_DIM, GRIPPER
from policy.envs.fixtures import FIXTURE_TOP, HANDLE_HEIGHT
from policy.envs.tasks import ArticulatedTask, LiftEnv, PickPlaceEnv

HOVER = 0.08  # m above a free object's grasp point, travelling to it and before descending
# m above a handle's grasp point: travelling there, the fingertips (13 mm below the TCP)
# pass about 5 cm above the cabinet and the door, whatever their yaw.
HANDLE_HOVER = FIXTURE_TOP - HANDLE_HEIGHT + 0.06
ALIGN_XY = 0.006  # m, horizontal error allowed before descending
ALIGN_YAW = 0.05  # rad
GRASP_Z = 0.005  # m, vertical error allowed before closing
GAIN = 1.0 / 0.02  # action per m of error (full speed beyond 2 cm)
YAW_GAIN = 10.0  # action per rad
CLOSING = 0.042  # m, finger opening below which the gripper is closing on the object
FULLY_CLOSED = 0.003  # m, finger opening at which a close has missed the object (the stops hold 2 mm)
CARRY_CLEARANCE = 0.06  # m, object above the goal table while carrying
LOWER_XY = 0.02  # m, object-to-goal distance across below which the carry turns to lowering
RELEASE_XY = 0.01  # m, object-to-goal distance across below which the gripper lets go...
RELEASE_Z = 0.01  # m, ...once the object is less than this above the goal


def _axes(quat) -> np.ndarray:
    matrix = np.empty(9)
    mujoco.mju_quat2Mat(matrix, np.asarray(quat, dtype=np.float64))
    return matrix.reshape(3, 3)


def _yaw_error(state: np.ndarray) -> float:
    """rad, the yaw that turns the tool x axis onto the object's x axis, wrapped to [-pi/2, pi/2)."""
    tool_x = _axes(state[STATE["tcp_quat"]])[:, 0]
    object_x = _axes(state[STATE["object_quat"]])[:, 0]
    error = np.arctan2(object_x[1], object_x[0]) - np.arctan2(tool_x[1], tool_x[0])
    return float((error + np.pi / 2) % np.pi - np.pi / 2)


def _action(move: np.ndarray, yaw: float, grip: float) -> np.ndarray:
    """(5,) action: TCP translation towards ``move`` (3,) m, yaw by ``yaw`` rad, ``grip`` in [-1, 1]."""
    action = np.zeros(ACTION_DIM)
    action[:3] = np.clip(GAIN * move, -1.0, 1.0)
    action[3] = np.clip(YAW_GAIN * yaw, -1.0, 1.0)
    action[GRIPPER] = grip
    return action


def _approach(state: np.ndarray, hover: float = HOVER) -> tuple[np.ndarray | None, np.ndarray]:
    """The approach and grasp phases: travel ``hover`` m above the grasp point, descend onto
    it, close. Returns (action, or None once both pads hold the object; (3,) m TCP-to-grasp-point
    error)."""
    tcp, target = state[STATE["tcp_pos"]], state[STATE["object_pos"]]
    error = target - tcp
    yaw = _yaw_error(state)
    if np.all(state[STATE["pad_force"]] > CONTACT_FORCE):
        return None, error
    opening = state[STATE["gripper"]].mean()
    if FULLY_CLOSED < opening < CLOSING and np.linalg.norm(error) < 0.015:  # closing: keep at it
        return _action(error, yaw, 1.0), error
    aligned = np.linalg.norm(error[:2]) < ALIGN_XY and abs(yaw) < ALIGN_YAW
    if aligned and abs(error[2]) < GRASP_Z:
        return _action(error, yaw, 1.0), error
    if aligned or (np.linalg.norm(error[:2]) < 2 * ALIGN_XY and error[2] < 0 and tcp[2] < target[2] + hover):
        return _action(error, yaw, -1.0), error
    travel = np.array([target[0], target[1], target[2] + hover]) - tcp
    if tcp[2] < target[2] + hover - 0.03:  # too low to travel sideways: rise first
        travel[:2] = 0.0
    return _action(travel, yaw, -1.0), error


def lift_controller(obs: dict) -> np.ndarray:
    state = obs["state"]
    action, error = _approach(state)
    if action is not None:
        return action
    goal = state[STATE["goal"]]
    lift = np.array([error[0], error[1], goal[2] + 0.03 - state[STATE["object_pos"]][2]])
    return _action(lift, _yaw_error(state), 1.0)


def _release(state: np.ndarray) -> np.ndarray | None:
    """The release phase of Pick and Place: once the object sits on the goal (within
    ``RELEASE_XY`` of it across and ``RELEASE_Z`` above), open the gripper, then rise. None
    before that."""
    obj, goal = state[STATE["object_pos"]], state[STATE["goal"]]
    if np.linalg.norm(goal[:2] - obj[:2]) > RELEASE_XY or obj[2] - goal[2] > RELEASE_Z:
        return None
    opened = state[STATE["gripper"]].min() > CLOSING
    rise = np.array([0.0, 0.0, goal[2] + HOVER - state[STATE["tcp_pos"]][2]]) if opened else np.zeros(3)
    return _action(rise, 0.0, -1.0)


def pick_place_controller(obs: dict) -> np.ndarray:
    state = obs["state"]
    release = _release(state)
    if release is not None:
        return release
    action, _ = _approach(state)
    if action is not None:
        return action
    obj, goal = state[STATE["object_pos"]], state[STATE["goal"]]
    offset = goal - obj
    carry = goal[2] + CARRY_CLEARANCE
    if np.linalg.norm(offset[:2]) > LOWER_XY:
        move = np.array([offset[0], offset[1], carry - obj[2]])
        if obj[2] < carry - 0.02:  # not yet above the goal table's edge: rise first
            move[:2] = 0.0
        return _action(move, 0.0, 1.0)
    return _action(offset, 0.0, 1.0)  # over the goal table: lower onto the goal, correcting across


def pull_controller(obs: dict) -> np.ndarray:
    state = obs["state"]
    action, error = _approach(state, HANDLE_HOVER)
    if action is not None:
        return action
    pull = _axes(state[STATE["object_quat"]])[:, 0]
    move = 0.6 * 0.02 * pull + [0.0, 0.0, error[2]]  # about 0.6 cm per step out along the post
    return _action(move, _yaw_error(state), 1.0)


def scripted_policy(env) -> Callable[[dict], np.ndarray]:
    """The scripted controller for ``env`` (a task env, possibly wrapped): a callable from an
    observation dict to a (5,) action."""
    task = env.unwrapped
    if isinstance(task, LiftEnv):
        return lift_controller
    if isinstance(task, PickPlaceEnv):
        return pick_place_controller
    if isinstance(task, ArticulatedTask):
        return pull_controller
    raise ValueError(f"env: expected a TARS task environment, got {type(task).__name__}")


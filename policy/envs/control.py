"""End-effector control: a normalised 7-D action to joint position targets by damped least squares.

Action ``a`` (7,) in [-1, 1]: ``a[0:3]`` translate the TCP target by up to ``max_translation``
(m per step) along world x, y, z; ``a[3:6]`` rotate it by up to ``max_rotation`` (rad per step)
about world x, y, z (a task may keep only the yaw component, ``a[5]``); ``a[6]`` is the
gripper, -1 fully open, +1 fully closed (each finger's position target is interpolated
linearly over ``RobotConfig.finger_range``; the finger servos are force-limited, so a closed
command on an object squeezes it with ``grip_force``).

The TCP target is a pose kept by the controller. Each step it is moved by the action and
clipped to the workspace box; the arm's commanded joint vector is then moved towards it by
``iterations`` damped-least-squares steps ``dq = J^T (J J^T + lambda^2 I)^-1 e`` on a private
``MjData`` holding the commanded configuration (so servo lag does not feed back into the
solve), with each joint's change limited to the UR5's maximum speed times the control period.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from policy.envs.robot import JOINTS, TCP, UR5_MAX_SPEED, UR5_RANGE

ACTION_DIM = 7


@dataclass(frozen=True)
class ControlConfig:
    """Control rate and inverse-kinematics settings.

    Attributes:
        timestep: s, physics step.
        substeps: physics steps per control step (control period = timestep * substeps).
        max_translation: m, TCP translation per step at |a| = 1.
        max_rotation: rad, TCP rotation per step at |a| = 1.
        yaw_only: keep only the rotation about world z.
        damping: lambda of the damped least squares, in m (and rad).
        iterations: DLS iterations per control step.
        workspace_low, workspace_high: (3,) m, box the TCP target is clipped to.
    """

    timestep: float = 0.002
    substeps: int = 10
    max_translation: float = 0.01
    max_rotation: float = 0.05
    yaw_only: bool = True
    damping: float = 0.05
    iterations: int = 2
    workspace_low: tuple = (0.2, -0.45, 0.012)
    workspace_high: tuple = (0.85, 0.45, 0.5)

    def __post_init__(self):
        for name in ("timestep", "max_translation", "max_rotation", "damping"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"{name}: expected a positive finite number (SI units), got {value!r}")
        for name in ("substeps", "iterations"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name}: expected a positive integer, got {value!r}")
        low, high = np.asarray(self.workspace_low, dtype=float), np.asarray(self.workspace_high, dtype=float)
        if low.shape != (3,) or high.shape != (3,) or not np.all(low < high):
            raise ValueError(f"workspace_low, workspace_high: expected (3,) m boxes with low < high, "
                             f"got {self.workspace_low} and {self.workspace_high}")

    @property
    def control_period(self) -> float:
        """s, time between actions."""
        return self.timestep * self.substeps


def validate_action(action) -> np.ndarray:
    """(7,) float64 copy of ``action`` clipped to [-1, 1]; ValueError naming ``action`` when it
    is not a finite 7-vector."""
    try:
        array = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"action: expected a numeric (7,) array in [-1, 1], got {action!r}") from error
    if array.shape != (ACTION_DIM,):
        raise ValueError(f"action: expected shape ({ACTION_DIM},) in [-1, 1], got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"action: expected finite values in [-1, 1], got {array}")
    return np.clip(array, -1.0, 1.0)


def rotation_error(target_quat, quat) -> np.ndarray:
    """(3,) rad, world-frame rotation vector taking orientation ``quat`` to ``target_quat``
    (both (4,) w, x, y, z)."""
    inverse = np.empty(4)
    mujoco.mju_negQuat(inverse, quat)
    difference = np.empty(4)
    mujoco.mju_mulQuat(difference, target_quat, inverse)
    if difference[0] < 0:
        difference = -difference
    error = np.empty(3)
    mujoco.mju_quat2Vel(error, difference, 1.0)
    return error


class EndEffectorController:
    """Keeps the TCP target and the commanded arm joints of one model (reached by name)."""

    def __init__(self, model: mujoco.MjModel, config: ControlConfig):
        self.model = model
        self.config = config
        self._data = mujoco.MjData(model)
        self._site = model.site(TCP).id
        self._qpos = np.array([model.joint(name).qposadr[0] for name in JOINTS])
        self._dofs = np.array([model.joint(name).dofadr[0] for name in JOINTS])
        self._low = np.array([r[0] for r in UR5_RANGE])
        self._high = np.array([r[1] for r in UR5_RANGE])
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self.q_command = np.zeros(len(JOINTS))
        self.target_pos = np.zeros(3)
        self.target_quat = np.array([1.0, 0, 0, 0])

    def tcp_pose(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics: ((3,) m position, (4,) quaternion) of the TCP at arm joints ``q`` (6,) rad."""
        self._data.qpos[self._qpos] = q
        mujoco.mj_kinematics(self.model, self._data)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, self._data.site_xmat[self._site])
        return self._data.site_xpos[self._site].copy(), quat

    def solve(self, q, target_pos, target_quat, iterations: int, max_step: float = np.inf) -> np.ndarray:
        """(6,) rad: ``iterations`` DLS steps from ``q`` towards the target pose, each joint moving
        at most ``max_step`` rad per iteration, within the joint ranges."""
        q = np.array(q, dtype=np.float64)
        lam2 = self.config.damping ** 2
        for _ in range(iterations):
            pos, quat = self.tcp_pose(q)
            error = np.concatenate([target_pos - pos, rotation_error(target_quat, quat)])
            mujoco.mj_comPos(self.model, self._data)
            mujoco.mj_jacSite(self.model, self._data, self._jacp, self._jacr, self._site)
            jac = np.vstack([self._jacp[:, self._dofs], self._jacr[:, self._dofs]])  # (6, 6)
            dq = jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(6), error)
            q = np.clip(q + np.clip(dq, -max_step, max_step), self._low, self._high)
        return q

    def reset(self, q, target_pos, target_quat) -> None:
        """Start from arm joints ``q`` (6,) rad with the TCP target at the given pose."""
        self.q_command = np.array(q, dtype=np.float64)
        self.target_pos = np.array(target_pos, dtype=np.float64)
        self.target_quat = np.array(target_quat, dtype=np.float64)

    def step(self, action: np.ndarray) -> np.ndarray:
        """Move the target by a validated action (7,) and return the new arm joint command (6,) rad."""
        config = self.config
        self.target_pos = np.clip(self.target_pos + config.max_translation * action[:3],
                                  config.workspace_low, config.workspace_high)
        rotation = config.max_rotation * action[3:6]
        if config.yaw_only:
            rotation = np.array([0.0, 0.0, rotation[2]])
        delta = np.empty(4)
        mujoco.mju_axisAngle2Quat(delta, rotation / max(np.linalg.norm(rotation), 1e-12),
                                  float(np.linalg.norm(rotation)))
        mujoco.mju_mulQuat(self.target_quat, delta.copy(), self.target_quat.copy())
        max_step = UR5_MAX_SPEED * config.control_period / config.iterations
        self.q_command = self.solve(self.q_command, self.target_pos, self.target_quat,
                                    config.iterations, max_step)
        return self.q_command

"""End-effector control: a normalised 5-D action to arm joint targets by damped least squares.

Action ``a`` (5,) in [-1, 1] (``ACTION_DIM``), every entry acting:

- ``a[0:3]`` translate the TCP target by up to ``max_translation`` (m per step) along world
  x, y, z;
- ``a[3]`` turns it about world z (yaw) by up to ``max_rotation`` (rad per step); the tool
  keeps pointing down;
- ``a[4]`` is the gripper, -1 fully open, +1 fully closed (each finger's position target is
  interpolated linearly over ``RobotConfig.finger_range``; the finger servos are
  force-limited, so a closed command on an object squeezes it with ``grip_force``).

The TCP target (a position and a yaw about the home orientation) is kept by the controller.
Each step:

1. it is moved by the action: the translation scaled into the unit ball (at most
   ``max_translation`` in any direction), approaching each face of the workspace box by at
   most ``BRAKING`` of its distance to it, so the arm slows down before the table instead of
   overshooting into it;
2. it is held to a lead over the *measured* TCP. In free space the target may lead by
   ``LEAD_GROWTH`` times the TCP's last step plus ``free_lead`` (the arm speeds up over a few
   steps). While the gripper touches anything, or did in the last ``CONTACT_MEMORY`` steps,
   it may only lead along the way the TCP is actually moving, plus ``max_lead`` (1 mm) in
   any other direction: a target cannot run ahead into a table, a fixture or a held object
   that stops the gripper, so the arm presses with at most its servo stiffness (15-25 kN/m at
   the TCP) times that millimetre. The yaw is held the same way, and the commanded tilt of the
   tool (which stays pointing down) at most ``max_angle_lead`` from the measured one, so a
   contact that tilts the gripper is not levered back with the wrists' full stiffness;
3. it is clipped into the reach ball and the workspace box.

The commanded arm joint vector is then moved towards the command pose by ``iterations``
damped-least-squares steps ``dq = J^T (J J^T + lambda^2 I)^-1 e`` on a private ``MjData``
holding the commanded configuration (so servo lag does not feed back into the solve), each
joint's change limited to the UR5's maximum speed times the control period and its value to
the joint's range. The environment ramps the servos from the previous command to this one
over the control period, feeding the command's velocity forward.

So the action sets where the target goes next, and the target follows it as far as the arm
can: from rest a full-speed action gets the TCP to 1 cm per step in about five steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from policy.envs.robot import JOINTS, TCP, UR5_MAX_SPEED, UR5_RANGE

ACTION_DIM = 5
GRIPPER = 4  # index of the gripper entry of an action
BRAKING = 0.5  # fraction of its distance to a workspace face the target may close per step
# steps after the last contact during which the contact leads still apply, so that a gripper
# bouncing off a fixture does not speed up into it again between touches
CONTACT_MEMORY = 10
LEAD_GROWTH = 1.5  # in free space the target may lead the TCP by this many of its last steps, plus free_lead


@dataclass(frozen=True)
class ControlConfig:
    """Control rate and inverse-kinematics settings.

    Attributes:
        timestep: s, physics step.
        substeps: physics steps per control step (control period = timestep * substeps).
        max_translation: m, TCP translation per step at |a| = 1.
        max_rotation: rad, TCP yaw per step at |a| = 1.
        damping: lambda of the damped least squares, in m (and rad).
        iterations: DLS iterations per control step.
        workspace_low, workspace_high: (3,) m, box the TCP target is clipped to. The floor
            keeps the fingertips (13 mm below the TCP) about 3 mm above the table.
        reach_centre, reach_radius: (3,) m and m, ball the TCP target is also kept in: what
            the arm reaches with the tool pointing down, moving there continuously from home
            (0.90 m from the base axis at the table, 0.61 m at 0.5 m height), with about 5 cm
            to spare.
        max_lead: m, while the gripper touches anything: how far the target may be from the
            TCP's last step repeated (``_contact_lead``). A blocked arm presses with about its
            servo stiffness (15-25 kN/m at the TCP) times this lead.
        max_angle_lead: rad, the same for the yaw; the tool's tilt is commanded at most this far
            back towards pointing down, so a gripper tilted by a contact is not levered back
            with the wrists' full stiffness.
        free_lead: m, while the gripper touches nothing: how far the target may be from the
            TCP beyond ``LEAD_GROWTH`` times its last step (``_free_lead``), which sets how fast
            the arm speeds up (from rest: 1.4, 3.4, 5.9, 9.3 mm, then 1 cm per step).
        free_angle_lead: rad, the same for the yaw and the tilt.
    """

    timestep: float = 0.002
    substeps: int = 10
    max_translation: float = 0.01
    max_rotation: float = 0.05
    damping: float = 0.05
    iterations: int = 2
    workspace_low: tuple = (0.2, -0.45, 0.016)
    workspace_high: tuple = (0.85, 0.45, 0.5)
    reach_centre: tuple = (0.0, 0.0, -0.19)
    reach_radius: float = 0.88
    max_lead: float = 0.001
    max_angle_lead: float = 0.0005
    free_lead: float = 0.002
    free_angle_lead: float = 0.01

    def __post_init__(self):
        for name in ("timestep", "max_translation", "max_rotation", "damping", "reach_radius", "max_lead",
                     "max_angle_lead", "free_lead", "free_angle_lead"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"{name}: expected a positive finite number (SI units), got {value!r}")
        for name in ("substeps", "iterations"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name}: expected a positive integer, got {value!r}")
        low, high = np.asarray(self.workspace_low, dtype=float), np.asarray(self.workspace_high, dtype=float)
        if low.shape != (3,) or high.shape != (3,) or not np.all(low < high):
            raise ValueError(f"workspace_low, workspace_high: expected (3,) m boxes with low < high, "
                             f"got {self.workspace_low} and {self.workspace_high}")
        centre = np.asarray(self.reach_centre, dtype=float)
        if centre.shape != (3,) or not np.all(np.isfinite(centre)):
            raise ValueError(f"reach_centre: expected a finite (3,) point in m, got {self.reach_centre}")

    @property
    def control_period(self) -> float:
        """s, time between actions."""
        return self.timestep * self.substeps


def validate_action(action) -> np.ndarray:
    """(5,) float64 copy of ``action`` clipped to [-1, 1]; ValueError naming ``action`` when it
    is not a finite 5-vector."""
    try:
        array = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"action: expected a numeric ({ACTION_DIM},) array in [-1, 1], got {action!r}") from error
    if array.shape != (ACTION_DIM,):
        raise ValueError(f"action: expected shape ({ACTION_DIM},) in [-1, 1] "
                         f"([dx, dy, dz, dyaw, gripper]), got {array.shape}")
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


def turned(quat, rotation) -> np.ndarray:
    """(4,) the orientation ``quat`` (4,) turned by the world-frame rotation vector ``rotation`` (3,) rad."""
    angle = float(np.linalg.norm(rotation))
    turn = np.array([1.0, 0.0, 0.0, 0.0])
    if angle > 0:
        mujoco.mju_axisAngle2Quat(turn, np.asarray(rotation, dtype=np.float64) / angle, angle)
    result = np.empty(4)
    mujoco.mju_mulQuat(result, turn, np.asarray(quat, dtype=np.float64))
    return result


def _clip_norm(vector: np.ndarray, limit: float) -> np.ndarray:
    """``vector`` scaled down to length ``limit`` when longer."""
    length = np.linalg.norm(vector)
    return vector * (limit / length) if length > limit else vector


def _free_lead(offset: np.ndarray, travel: np.ndarray, limit: float) -> np.ndarray:
    """``offset`` (n,) from the measured TCP, shortened (direction kept) to at most
    ``LEAD_GROWTH`` times the length of the TCP's last step ``travel`` (n,) plus ``limit``: in
    free space a moving arm may speed up by half its speed per step."""
    return _clip_norm(offset, LEAD_GROWTH * float(np.linalg.norm(travel)) + limit)


def _contact_lead(offset: np.ndarray, travel: np.ndarray, limit: float) -> np.ndarray:
    """``offset`` (n,) from the measured TCP, moved to within ``limit`` of the TCP's last step
    ``travel`` (n,) repeated (the segment from 0 to ``travel``): in contact the target only
    leads along the way the TCP is actually moving, so a direction something blocks gets no
    more than ``limit``."""
    reach = np.clip(offset @ travel / max(float(travel @ travel), 1e-18), 0.0, 1.0)
    return reach * travel + _clip_norm(offset - reach * travel, limit)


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
        self._base_quat = np.array([1.0, 0, 0, 0])
        self.reset(self.q_command, np.zeros(3), self._base_quat)

    @property
    def target_quat(self) -> np.ndarray:
        """(4,) the target orientation: the reset orientation turned by ``target_yaw``."""
        return turned(self._base_quat, [0.0, 0.0, self.target_yaw])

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
        """Start from arm joints ``q`` (6,) rad with the TCP target and command at the given
        pose (``target_quat`` (4,) is the orientation that yaw 0 means)."""
        self.q_command = np.array(q, dtype=np.float64)
        self.target_pos = np.array(target_pos, dtype=np.float64)
        self.target_yaw = 0.0
        self._base_quat = np.array(target_quat, dtype=np.float64)
        self.command_quat = self._base_quat.copy()
        self._free_steps = CONTACT_MEMORY + 1  # steps since the gripper last touched anything
        self._last_pos, self._last_quat = self.target_pos.copy(), self._base_quat.copy()  # measured TCP

    def _in_workspace(self, point: np.ndarray) -> np.ndarray:
        """(3,) m, ``point`` (3,) m moved into the reach ball, then into the workspace box."""
        config = self.config
        centre = np.asarray(config.reach_centre, dtype=np.float64)
        point = centre + _clip_norm(point - centre, config.reach_radius)
        return np.clip(point, config.workspace_low, config.workspace_high)

    def _braked_step(self, move: np.ndarray) -> np.ndarray:
        """(3,) m, the target's step for the translation entries ``move`` (3,) of an action:
        ``max_translation`` times ``move`` scaled into the unit ball, approaching each face of
        the workspace box by at most ``BRAKING`` times the target's distance to it (so the arm
        slows down before a face instead of overshooting it)."""
        config = self.config
        step = config.max_translation * _clip_norm(move, 1.0)
        room_low = np.maximum(self.target_pos - config.workspace_low, 0.0)
        room_high = np.maximum(config.workspace_high - self.target_pos, 0.0)
        return np.clip(step, -BRAKING * room_low, BRAKING * room_high)

    def _move(self, action: np.ndarray, tcp_pos: np.ndarray, tcp_quat: np.ndarray, touching: bool) -> None:
        """Move the target by ``action`` (5,), then hold it to the workspace and to the leads
        over the measured TCP ``tcp_pos`` (3,) m, ``tcp_quat`` (4,): the contact leads when the
        gripper is ``touching`` anything or was during the last ``CONTACT_MEMORY`` steps, else
        the free ones."""
        config = self.config
        travel = tcp_pos - self._last_pos
        turn = rotation_error(tcp_quat, self._last_quat)[2:]  # (1,) rad about world z
        self._last_pos, self._last_quat = tcp_pos.copy(), tcp_quat.copy()
        self._free_steps = 0 if touching else self._free_steps + 1
        if self._free_steps <= CONTACT_MEMORY:
            lead, limit, angle_limit = _contact_lead, config.max_lead, config.max_angle_lead
        else:
            lead, limit, angle_limit = _free_lead, config.free_lead, config.free_angle_lead
        target = self.target_pos + self._braked_step(action[:3])
        self.target_pos = self._in_workspace(tcp_pos + lead(target - tcp_pos, travel, limit))
        self.target_yaw += config.max_rotation * action[3]
        offset = rotation_error(self.target_quat, tcp_quat)  # (3,) rad, world frame, target from measured
        yaw = lead(offset[2:], turn, angle_limit)
        self.target_yaw -= float(offset[2] - yaw[0])
        self.command_quat = turned(tcp_quat, np.concatenate([_clip_norm(offset[:2], angle_limit), yaw]))

    def step(self, action: np.ndarray, tcp_pos: np.ndarray, tcp_quat: np.ndarray,
             touching: bool) -> tuple[np.ndarray, np.ndarray]:
        """Move the target by a validated action (5,), given the measured TCP position (3,) m
        and orientation (4,) and whether the gripper touches anything; returns the new arm
        joint command (6,) rad and its velocity over the control period (6,) rad/s."""
        self._move(action, tcp_pos, tcp_quat, touching)
        config = self.config
        max_step = UR5_MAX_SPEED * config.control_period / config.iterations
        previous = self.q_command
        self.q_command = self.solve(previous, self.target_pos, self.command_quat, config.iterations, max_step)
        return self.q_command, (self.q_command - previous) / config.control_period

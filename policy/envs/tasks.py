"""The four TARS tasks: Lift, Pick and Place, Pull Drawer, Open Door.

Success criteria (TARS): Lift, the object at least ``LIFT_HEIGHT`` above its resting height
while both pads touch it; Pick and Place, the object placed: resting (slower than
``REST_SPEED`` and ``REST_SPIN``) on the raised table within ``PLACE_TOLERANCE`` of the goal,
with no part of the gripper touching it (let go); Pull Drawer, the drawer opened by at least
``DRAWER_OPENING`` while both pads touch the drawer (its handle is the only part they can
reach); Open Door, the door opened by at least ``DOOR_OPENING`` while both pads touch the door
at its handle.

Progress (the reward's shaping, ``policy.envs.base``): Lift, the height gained over
``LIFT_HEIGHT``; Pick and Place, the mean of ``1 - d / d0`` and ``1 - tanh(d / PLACE_SCALE)``
(d the object's distance to the goal, d0 at the start: the first pays for carrying, the second
for the last centimetres, where the first changes by only 2% a centimetre); Pull Drawer and Open Door, the opening over its threshold. Each is clipped to
[0, 1] and counts only while both pads touch. Pick and Place also pays for letting go: with
the object within ``PLACE_TOLERANCE`` of the goal, the grasp terms count as earned while the
gripper still holds it, and once no part of the gripper touches it the step pays 1 (what
success pays), so opening the gripper on the goal never lowers the reward.

Pose randomisation: free objects are placed uniformly within +-0.15 m in x and y of their
centre and +-0.785 rad in yaw. The drawer cabinet and the door frame are placed by their
handle: its grasp point is uniform within +-0.15 m in x and y of ``ArticulatedTask.placement``'s
centre, and the fixture's facing (its pull direction) is uniform within +-0.785 rad of the
direction from the handle towards the robot base; the fixture is turned about the vertical
through the handle's grasp point, so the handle stays within the arm's reach with the gripper
pointing down whatever the yaw.
"""

from __future__ import annotations

import mujoco
import numpy as np

from policy.envs import TASKS
from policy.envs.base import Placement, TarsEnv
from policy.envs.fixtures import (DOOR, DOOR_JOINT, DRAWER, DRAWER_JOINT, GOAL_TABLE, HANDLE, add_door, add_drawer, add_goal_table,
                                  yaw_quat)
from policy.envs.objects import TRAIN_OBJECT, add_object, get_object

LIFT_HEIGHT = 0.10  # m
PLACE_TOLERANCE = 0.03  # m
PLACE_SCALE = 0.05  # m, distance to the goal at which the placing term of the progress has fallen to 1 - tanh(1)
DRAWER_OPENING = 0.10  # m
DOOR_OPENING = 0.2  # rad
REST_CLEARANCE = 0.002  # m, gap between an object's lowest point and the table at placement
REST_SPEED = 0.02  # m/s, a placed object moving slower than this is at rest
REST_SPIN = 0.5  # rad/s, and turning slower than this
OBJECT = "object"


class ObjectTask(TarsEnv):
    """A task with one free object from ``policy.envs.objects`` (``object_name``)."""

    placement = Placement((0.5, 0.0))

    def __init__(self, object_name: str = TRAIN_OBJECT, **kwargs):
        self.shape = get_object(object_name)
        super().__init__(**kwargs)
        self._body = self.model.body(OBJECT).id
        joint = self.model.joint(OBJECT)
        self._qpos = joint.qposadr[0]
        self._dof = joint.dofadr[0]
        self._geoms = np.flatnonzero(self.model.geom_bodyid == self._body)
        self.rest_pos = np.zeros(3)

    def _build_task(self, spec: mujoco.MjSpec) -> None:
        add_object(spec, self.shape, OBJECT)

    def _bottom(self) -> float:
        """m, lowest point of the object's geoms in the world at the current kinematics."""
        data, model = self.data, self.model
        lowest = np.inf
        for g in self._geoms:
            rotation = data.geom_xmat[g].reshape(3, 3)
            centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
            lowest = min(lowest, data.geom_xpos[g, 2] + rotation[2] @ centre - np.abs(rotation[2]) @ half)
        return lowest

    def _place_object(self, xy: np.ndarray, yaw: float, floor: float) -> None:
        """Put the object at ``xy`` with ``yaw``, its lowest point ``REST_CLEARANCE`` above ``floor``."""
        qpos = self.data.qpos
        qpos[self._qpos:self._qpos + 3] = [xy[0], xy[1], 0.0]
        qpos[self._qpos + 3:self._qpos + 7] = yaw_quat(yaw)
        mujoco.mj_kinematics(self.model, self.data)
        qpos[self._qpos + 2] = floor + REST_CLEARANCE - self._bottom()

    def _reset_task(self, rng: np.random.Generator) -> None:
        xy, yaw = self.placement.sample(rng)
        self._place_object(xy, yaw, 0.0)

    def _after_settle(self) -> None:
        self.rest_pos = self.data.xpos[self._body].copy()

    def _grasped_body(self):
        return self._body

    def _object_pose(self):
        data = self.data
        velocity = data.qvel[self._dof:self._dof + 6]
        return data.xpos[self._body].copy(), data.xquat[self._body].copy(), velocity.copy()

    def object_contacts(self) -> list[str]:
        """Names of the geoms touching the object now."""
        names = []
        for contact in self.data.contact[:self.data.ncon]:
            pair = (contact.geom1, contact.geom2)
            if self.model.geom_bodyid[pair[0]] == self._body or self.model.geom_bodyid[pair[1]] == self._body:
                other = pair[1] if self.model.geom_bodyid[pair[0]] == self._body else pair[0]
                names.append(self.model.geom(other).name)
        return names


class LiftEnv(ObjectTask):
    """``tars/Lift-v0``: lift the object ``LIFT_HEIGHT`` off the table."""

    default_horizon = TASKS["Lift"][1]

    def _goal(self):
        return self.rest_pos + [0.0, 0.0, LIFT_HEIGHT]

    def _progress(self):
        return float(np.clip((self.data.xpos[self._body, 2] - self.rest_pos[2]) / LIFT_HEIGHT, 0.0, 1.0))

    def _success(self, both_contact):
        return both_contact and self.data.xpos[self._body, 2] - self.rest_pos[2] >= LIFT_HEIGHT


class PickPlaceEnv(ObjectTask):
    """``tars/PickPlace-v0``: carry the object onto the raised table and let go of it there,
    within ``PLACE_TOLERANCE`` of the goal (where its origin would be if it rested there).

    The goal is the centre of the goal table's top, and the table moves with it (``goal_placement``,
    drawn at every reset): a policy that sees only the camera's cloud finds the goal where it
    sees the table. (The goal itself is a site, which neither the depth camera nor the renderer
    sees.)"""

    default_horizon = TASKS["PickPlace"][1]
    placement = Placement((0.5, -0.13))
    goal_placement = Placement((0.5, 0.3), xy=0.05, yaw=0.0)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._goal_table = self.model.geom(GOAL_TABLE).id
        self._goal_table_body = self.model.body(GOAL_TABLE).id

    def _build_task(self, spec):
        super()._build_task(spec)
        add_goal_table(spec)

    def _reset_task(self, rng):
        super()._reset_task(rng)
        self._goal_xy, _ = self.goal_placement.sample(rng)
        self.model.body_pos[self._goal_table_body, :2] = self._goal_xy

    def _after_settle(self):
        super()._after_settle()
        height = self.model.body_pos[self._goal_table_body, 2]
        self.goal = np.array([self._goal_xy[0], self._goal_xy[1], self.rest_pos[2] + height])
        self._start_distance = float(np.linalg.norm(self.goal - self.rest_pos))

    def _goal(self):
        return self.goal

    def _distance(self) -> float:
        return float(np.linalg.norm(self.data.xpos[self._body] - self.goal))

    def _progress(self):
        distance = self._distance()
        carried = np.clip(1.0 - distance / self._start_distance, 0.0, 1.0)
        return float(0.5 * carried + 0.5 * (1.0 - np.tanh(distance / PLACE_SCALE)))

    def _on_goal_table(self) -> bool:
        """Whether the object touches the goal table."""
        geoms = self.data.contact.geom.reshape(-1, 2)
        bodies = self.model.geom_bodyid[geoms]
        return bool(np.any(((geoms[:, 0] == self._goal_table) & (bodies[:, 1] == self._body))
                           | ((geoms[:, 1] == self._goal_table) & (bodies[:, 0] == self._body))))

    def _at_rest(self) -> bool:
        """Whether the object moves slower than ``REST_SPEED`` and turns slower than ``REST_SPIN``."""
        velocity = self.data.qvel[self._dof:self._dof + 6]
        return bool(np.linalg.norm(velocity[:3]) < REST_SPEED and np.linalg.norm(velocity[3:]) < REST_SPIN)

    def _shaping(self, contact):
        if self._distance() >= PLACE_TOLERANCE:
            return super()._shaping(contact)
        if not self.gripper_touching(self._body):
            return 1.0  # let go on the goal: what success pays, until it comes to rest
        return super()._shaping(np.ones(2, dtype=bool))  # on the goal, still held: the grasp terms are earned

    def _success(self, both_contact):
        return (self._distance() < PLACE_TOLERANCE and self._on_goal_table() and self._at_rest()
                and not self.gripper_touching(self._body))


class ArticulatedTask(TarsEnv):
    """A task whose grasped thing is the handle of a fixture on a joint.

    ``placement`` is the handle's grasp point (centre and +-``xy`` m) and the fixture's yaw
    (+-``yaw`` rad) about the nominal facing, towards the robot base (see the module
    docstring).
    """

    placement = Placement((0.6, 0.0))
    fixture: str
    moving_body: str
    joint: str
    threshold: float

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        model = self.model
        self._fixture = model.body(self.fixture).id
        self._moving = model.body(self.moving_body).id
        self._handle = model.site(HANDLE).id
        self._joint_qpos = model.joint(self.joint).qposadr[0]
        self._velocity = np.zeros(6)
        # (2,) m, the grasp point in the fixture's frame with the joint at 0 (the moving body
        # is not rotated in it).
        self._handle_offset = model.body_pos[self._moving, :2] + model.site_pos[self._handle, :2]

    def _reset_task(self, rng):
        handle, offset = self.placement.sample(rng)
        yaw = np.arctan2(handle[1], handle[0]) + offset  # fixture -x (facing) towards the base, turned
        rotation = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        origin = handle - rotation @ self._handle_offset
        self.model.body_pos[self._fixture] = [origin[0], origin[1], 0.0]
        self.model.body_quat[self._fixture] = yaw_quat(yaw)

    def _grasped_body(self):
        return self._moving

    def _object_pose(self):
        data = self.data
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, data.site_xmat[self._handle])
        mujoco.mj_objectVelocity(self.model, data, mujoco.mjtObj.mjOBJ_SITE, self._handle, self._velocity, 0)
        return data.site_xpos[self._handle].copy(), quat, np.concatenate([self._velocity[3:], self._velocity[:3]])

    def _goal(self):
        return np.zeros(3)

    def _articulation(self):
        return float(self.data.qpos[self._joint_qpos])

    def _progress(self):
        return float(np.clip(self._articulation() / self.threshold, 0.0, 1.0))

    def _success(self, both_contact):
        return both_contact and self._articulation() >= self.threshold


class PullDrawerEnv(ArticulatedTask):
    """``tars/PullDrawer-v0``: pull the drawer open by ``DRAWER_OPENING``."""

    fixture, moving_body, joint, threshold = "cabinet", DRAWER, DRAWER_JOINT, DRAWER_OPENING
    default_horizon = TASKS["PullDrawer"][1]

    def _build_task(self, spec):
        add_drawer(spec)


class OpenDoorEnv(ArticulatedTask):
    """``tars/OpenDoor-v0``: open the door by ``DOOR_OPENING`` with its handle."""

    fixture, moving_body, joint, threshold = "door_frame", DOOR, DOOR_JOINT, DOOR_OPENING
    default_horizon = TASKS["OpenDoor"][1]

    def _build_task(self, spec):
        add_door(spec)

"""Static scenery and articulated fixtures: the table, the raised goal table, a drawer, a door.

The table top is the plane ``z = 0`` of the world, the robot base sits on it at the origin
and the workspace lies along ``+x``. The drawer and the door face the robot (their pull
direction is ``-x`` of their base frame) and carry the same handle: a horizontal post of
radius ``HANDLE_RADIUS`` sticking out towards the robot, ending in a knob, grasped from
above with the fingers closing across it. The handle's site ``handle`` has ``x`` along the
post out of the face (the pull direction) and ``y`` across it (the closing direction).
"""

from __future__ import annotations

import mujoco
import numpy as np

from policy.envs.robot import SCENE_CONAFFINITY, SCENE_CONTYPE

TABLE = "table"
GOAL_TABLE = "goal_table"
GOAL_TABLE_HEIGHT = 0.2  # m, the Pick and Place target table is this much higher
HANDLE = "handle"
HANDLE_RADIUS = 0.009
HANDLE_LENGTH = 0.07
HANDLE_GRASP = 0.04  # m, from the face to the grasp point on the post
HANDLE_HEIGHT = 0.1  # m above the table
FIXTURE_TOP = 0.21  # m above the table: the tops of the cabinet and the door, below the gripper at home
DRAWER, DRAWER_JOINT = "drawer", "drawer_slide"
DOOR, DOOR_JOINT = "door", "door_hinge"
DOOR_HANDLE_RADIUS = 0.25  # m, hinge axis to handle
_BOX = mujoco.mjtGeom.mjGEOM_BOX
_SCENE = {"contype": SCENE_CONTYPE, "conaffinity": SCENE_CONAFFINITY}


def add_table(spec: mujoco.MjSpec) -> None:
    """The 1.4 x 1.4 m table whose top is ``z = 0``."""
    spec.worldbody.add_geom(name=TABLE, type=_BOX, size=[0.7, 0.7, 0.025], pos=[0.35, 0, -0.025],
                            rgba=[0.55, 0.45, 0.35, 1], friction=[0.6, 0.005, 0.0001], **_SCENE)


def add_goal_table(spec: mujoco.MjSpec) -> mujoco.MjsBody:
    """A 0.3 x 0.2 m table ``GOAL_TABLE_HEIGHT`` high; its body origin is the centre of its top."""
    body = spec.worldbody.add_body(name=GOAL_TABLE, pos=[0.5, 0.3, GOAL_TABLE_HEIGHT])
    body.add_geom(name=GOAL_TABLE, type=_BOX, size=[0.15, 0.1, GOAL_TABLE_HEIGHT / 2],
                  pos=[0, 0, -GOAL_TABLE_HEIGHT / 2], rgba=[0.45, 0.5, 0.4, 1], **_SCENE)
    body.add_site(name="goal", pos=[0, 0, 0], size=[0.01, 0, 0], rgba=[0, 1, 0, 0.5])
    return body


def _add_handle(body: mujoco.MjsBody, pos) -> None:
    """Post and knob sticking out along ``-x`` of ``body`` from the face point ``pos``."""
    x, y, z = pos
    body.add_geom(name=f"{body.name}_post", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[HANDLE_RADIUS, 0, 0],
                  fromto=[x, y, z, x - HANDLE_LENGTH, y, z], rgba=[0.7, 0.7, 0.7, 1], **_SCENE)
    body.add_geom(name=f"{body.name}_knob", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.016, 0, 0],
                  pos=[x - HANDLE_LENGTH, y, z], rgba=[0.7, 0.7, 0.7, 1], **_SCENE)
    # Site frame: x = -x of the body (out of the face), y = -y, z = z.
    body.add_site(name=HANDLE, pos=[x - HANDLE_GRASP, y, z], quat=[0, 0, 0, 1], size=[0.005, 0, 0])


def add_drawer(spec: mujoco.MjSpec) -> mujoco.MjsBody:
    """A cabinet (body ``cabinet``, origin on the table under its front face) with a drawer on
    a slide joint ``DRAWER_JOINT`` (m, 0 closed, positive open, up to 0.25 m)."""
    cabinet = spec.worldbody.add_body(name="cabinet", pos=[0.7, 0, 0])
    cabinet.add_geom(name="cabinet_top", type=_BOX, size=[0.15, 0.17, 0.01], pos=[0.15, 0, FIXTURE_TOP - 0.01],
                     rgba=[0.5, 0.35, 0.25, 1], **_SCENE)
    for side in (-1, 1):
        cabinet.add_geom(name=f"cabinet_side{side + 1}", type=_BOX, size=[0.15, 0.01, 0.1],
                         pos=[0.15, side * 0.16, 0.1], rgba=[0.5, 0.35, 0.25, 1], **_SCENE)
    drawer = cabinet.add_body(name=DRAWER, pos=[0, 0, 0])
    drawer.add_joint(name=DRAWER_JOINT, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[-1, 0, 0], range=[0, 0.25],
                     damping=5.0, frictionloss=0.5, solref_limit=[0.004, 1.0])
    drawer.add_geom(name="drawer_front", type=_BOX, size=[0.01, 0.148, 0.085], pos=[0.01, 0, 0.095],
                    rgba=[0.65, 0.45, 0.3, 1], mass=0.3, **_SCENE)
    drawer.add_geom(name="drawer_bottom", type=_BOX, size=[0.13, 0.14, 0.005], pos=[0.15, 0, 0.02],
                    rgba=[0.6, 0.45, 0.3, 1], mass=0.4, **_SCENE)
    _add_handle(drawer, (0.0, 0.0, HANDLE_HEIGHT))
    spec.add_exclude(bodyname1="cabinet", bodyname2=DRAWER)
    return cabinet


def add_door(spec: mujoco.MjSpec) -> mujoco.MjsBody:
    """A door frame (body ``door_frame``, origin on the table at the hinge) with a door on a
    hinge ``DOOR_JOINT`` about the vertical (rad, 0 closed, positive opening towards the
    robot) and a handle ``DOOR_HANDLE_RADIUS`` from the hinge."""
    frame = spec.worldbody.add_body(name="door_frame", pos=[0.7, 0.15, 0])
    frame.add_geom(name="door_jamb", type=_BOX, size=[0.02, 0.01, FIXTURE_TOP / 2],
                   pos=[0.02, 0.01, FIXTURE_TOP / 2],
                   rgba=[0.4, 0.3, 0.25, 1], **_SCENE)
    door = frame.add_body(name=DOOR, pos=[0, 0, 0])
    door.add_joint(name=DOOR_JOINT, type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, -1], range=[0, 1.4],
                   damping=0.5, frictionloss=0.1, solref_limit=[0.004, 1.0])
    door.add_geom(name="door_panel", type=_BOX, size=[0.01, 0.145, FIXTURE_TOP / 2 - 0.005],
                  pos=[0.01, -0.155, FIXTURE_TOP / 2 + 0.005],
                  rgba=[0.6, 0.5, 0.35, 1], mass=1.0, **_SCENE)
    _add_handle(door, (0.0, -DOOR_HANDLE_RADIUS, HANDLE_HEIGHT))
    spec.add_exclude(bodyname1="door_frame", bodyname2=DOOR)
    return frame


def yaw_quat(yaw: float) -> np.ndarray:
    """(4,) w, x, y, z quaternion of a rotation by ``yaw`` rad about world z."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])

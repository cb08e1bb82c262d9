"""The UR5 arm and its two-finger tactile gripper, built in code into a ``mujoco.MjSpec``.

The arm follows the published UR5 Denavit-Hartenberg parameters (Universal Robots): link
``i`` is placed from link ``i - 1`` by ``Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; each body
turns about its own ``z`` axis. Every link has one collision capsule from its origin to the
next joint, with the published link mass. The gripper hangs off the flange (tool frame:
``+z`` out of the flange, the approach direction): a palm and two fingers on slide joints
along the tool ``y`` axis, each carrying a GelSight Mini pad (``tactile.sim.gelsight_pad``)
on its inner face. A finger's joint value is the distance (m) of its gel surface from the
gripper's centre plane, so the gap between the gels is the sum of both.

Control (see ``policy.envs.control``): torque-limited joint position servos with velocity
feed-forward and gravity compensation on the arm, force-limited position servos on the
fingers. The gripper's rigid parts (palm, fingers, pad housings) have stiff contacts
(``RIGID_SOLREF``) and the finger stops are nearly rigid, so a finger that hits a fixture
neither sinks into it nor passes its stop.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from tactile.gelsight.geometry import PadGeometry
from tactile.sim.gelsight_pad import GelSightPadConfig, attach_gelsight_pad

# Published UR5 kinematics (Universal Robots, "DH parameters for calculations of kinematics
# and dynamics"): d (m), a (m), alpha (rad), link mass (kg).
UR5_D = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
UR5_A = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
UR5_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
UR5_MASS = (3.7, 8.393, 2.275, 1.219, 1.219, 0.1879)
# Joint ranges: +-360 deg on every joint except the elbow (+-180 deg, self-collision);
# maximum joint speed 180 deg/s.
UR5_RANGE = ((-2 * np.pi, 2 * np.pi),) * 2 + ((-np.pi, np.pi),) + ((-2 * np.pi, 2 * np.pi),) * 3
UR5_MAX_SPEED = np.pi
JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
LINK_RADII = (0.06, 0.054, 0.045, 0.04, 0.04, 0.035)
FINGERS = ("left_finger", "right_finger")
PADS = ("left_pad", "right_pad")
TCP = "tcp"
FLANGE = "flange"

# Collision groups: the arm's capsules (contype 2) hit only the scenery (conaffinity 2); the
# gripper, objects and scenery are in group 1 and hit each other.
ARM_CONTYPE, ARM_CONAFFINITY = 2, 0
SCENE_CONTYPE, SCENE_CONAFFINITY = 1, 3
# Contact softness (time constant s, damping ratio) of the gripper's rigid parts: MuJoCo's
# default (0.02 s) lets a finger sink about a centimetre into a table it hits at 0.5 m/s.
RIGID_SOLREF = (0.005, 1.0)
# Impedance of the finger joints' end stops: nearly rigid from the first 0.1 mm (MuJoCo's
# default, 0.9-0.95 over 1 mm, lets a finger that hits a fixture pass its stop by millimetres).
FINGER_LIMIT_SOLIMP = (0.99, 0.999, 0.0001, 0.5, 2.0)
FINGER_LIMIT_MARGIN = 0.001  # m, the stops act this far inside the range, so a moving finger stays in it


def default_pad_config() -> GelSightPadConfig:
    """The pad of the manipulation world: the published Mini with an 8-pixel ray stride,
    a 30 x 40 height map (1200 rays per pad per reading)."""
    return GelSightPadConfig(geometry=PadGeometry(ray_stride=8))


@dataclass(frozen=True)
class RobotConfig:
    """Servo and gripper parameters.

    Attributes:
        kp: (6,) N*m/rad, arm position-servo gains (shoulder to wrist).
        damping: (6,) N*m*s/rad, the arm servos' derivative gains, on the velocity error
            (the command's velocity is fed forward, ``servo_lead``).
        armature: (6,) kg*m^2, reflected rotor inertia of the geared joints.
        torque_limit: (6,) N*m, the arm servos' force limits: the UR5's rated joint torques
            (150 N*m base to elbow, 28 N*m wrists).
        finger_range: (min, max) m, gel-surface distance from the centre plane per finger.
        finger_kp: N/m, finger position-servo gain.
        grip_force: N, force limit of each finger servo (the squeeze on a grasped object).
        finger_damping: N*s/m, finger joint damping; ``grip_force / finger_damping`` (0.15 m/s)
            is the fastest a finger moves, as a real gripper's fingers close.
        finger_length: m, from the palm's face to the pad centre along the tool z axis.
        palm_depth: m, palm thickness along the tool z axis.
        pad: the GelSight pad parameters.
    """

    kp: tuple = (8000.0, 8000.0, 6000.0, 2000.0, 2000.0, 2000.0)
    damping: tuple = (250.0, 250.0, 180.0, 40.0, 40.0, 40.0)
    armature: tuple = (1.0, 1.0, 0.5, 0.2, 0.2, 0.2)
    torque_limit: tuple = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
    finger_range: tuple = (0.001, 0.045)
    finger_kp: float = 1000.0
    grip_force: float = 15.0
    finger_damping: float = 100.0
    finger_length: float = 0.10
    palm_depth: float = 0.05
    pad: GelSightPadConfig = field(default_factory=default_pad_config)

    def __post_init__(self):
        for name in ("kp", "damping", "armature", "torque_limit"):
            value = getattr(self, name)
            try:
                array = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                array = np.empty(0)
            if array.shape != (len(JOINTS),) or not np.all(np.isfinite(array)) or not np.all(array > 0):
                raise ValueError(f"{name}: expected {len(JOINTS)} positive finite values (one per arm joint, "
                                 f"SI units), got {value!r}")
        for name in ("finger_kp", "grip_force", "finger_damping", "finger_length", "palm_depth"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"{name}: expected a positive finite number (SI units), got {value!r}")
        low, high = _pair(self.finger_range)
        if not 0 <= low < high:
            raise ValueError(f"finger_range: expected (min, max) m with 0 <= min < max, got {self.finger_range!r}")
        if not isinstance(self.pad, GelSightPadConfig):
            raise ValueError(f"pad: expected a GelSightPadConfig, got {type(self.pad).__name__}")

    @property
    def servo_lead(self) -> np.ndarray:
        """(6,) s, ``damping / kp``: an arm servo driven to ``q + servo_lead * qdot`` pushes
        with ``kp (q - q_joint) + damping (qdot - qdot_joint)``, tracking a moving command
        without the lag the joint damping would otherwise need."""
        return np.asarray(self.damping, dtype=np.float64) / np.asarray(self.kp, dtype=np.float64)

    @property
    def tcp_offset(self) -> float:
        """m, flange to tool centre point (between the pad centres) along the tool z axis."""
        return self.palm_depth + self.finger_length


def _pair(value) -> tuple[float, float]:
    """``value`` as two finite floats, or (nan, nan) when it is not a pair of numbers."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return np.nan, np.nan
    if array.shape != (2,) or not np.all(np.isfinite(array)):
        return np.nan, np.nan
    return float(array[0]), float(array[1])


def _quat_from_matrix(matrix) -> list:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.asarray(matrix, dtype=np.float64).ravel())
    return quat.tolist()


def _add_arm(spec: mujoco.MjSpec, config: RobotConfig, base_pos) -> mujoco.MjsBody:
    """The six links; returns the flange body."""
    parent = spec.worldbody.add_body(name="base", pos=list(base_pos))
    parent.add_geom(name="base_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.075, 0.02, 0],
                    pos=[0, 0, 0.02], rgba=[0.3, 0.3, 0.35, 1], contype=ARM_CONTYPE,
                    conaffinity=ARM_CONAFFINITY, mass=4.0)
    pos, quat = [0, 0, 0], [1, 0, 0, 0]
    for i, name in enumerate(JOINTS):
        body = parent.add_body(name=f"{name}_link", pos=pos, quat=quat, gravcomp=1.0)
        body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1],
                       range=list(UR5_RANGE[i]), armature=config.armature[i])
        end = np.array([UR5_A[i], 0.0, UR5_D[i]])
        body.add_geom(name=f"{name}_geom", type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, *end],
                      size=[LINK_RADII[i], 0, 0], rgba=[0.55, 0.6, 0.68, 1], mass=UR5_MASS[i],
                      contype=ARM_CONTYPE, conaffinity=ARM_CONAFFINITY)
        pos = end.tolist()
        quat = [np.cos(UR5_ALPHA[i] / 2), np.sin(UR5_ALPHA[i] / 2), 0.0, 0.0]
        parent = body
    return parent.add_body(name=FLANGE, pos=pos, quat=quat, gravcomp=1.0)


def _stiffen(geom: mujoco.MjsGeom) -> None:
    """Give a rigid gripper part (palm, finger, pad housing) the stiff contact ``RIGID_SOLREF``,
    governing its contacts (priority over the scenery's default softness)."""
    geom.solref = list(RIGID_SOLREF)
    geom.priority = 1


def _add_gripper(spec: mujoco.MjSpec, flange: mujoco.MjsBody, config: RobotConfig) -> None:
    """Palm, two fingers with pads, the TCP site and the finger actuators."""
    palm_half = config.palm_depth / 2
    palm = flange.add_geom(name="palm", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 0.085, palm_half],
                           pos=[0, 0, palm_half], rgba=[0.2, 0.2, 0.22, 1], mass=0.6)
    _stiffen(palm)
    flange.add_site(name=TCP, pos=[0, 0, config.tcp_offset], size=[0.004, 0, 0])
    housing = config.pad.geometry.gel_thickness + config.pad.housing_depth
    pad_half_length = config.pad.geometry.size[0] / 2 + config.pad.housing_margin
    finger_top = config.finger_length + pad_half_length + 0.001
    for side, finger, pad in ((1.0, FINGERS[0], PADS[0]), (-1.0, FINGERS[1], PADS[1])):
        body = flange.add_body(name=finger, pos=[0, 0, config.palm_depth], gravcomp=1.0)
        body.add_joint(name=finger, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, side, 0],
                       range=list(config.finger_range), damping=config.finger_damping, solref_limit=[0.004, 1.0],
                       solimp_limit=list(FINGER_LIMIT_SOLIMP), margin=FINGER_LIMIT_MARGIN)
        _stiffen(body.add_geom(name=f"{finger}_geom", type=mujoco.mjtGeom.mjGEOM_BOX,
                               size=[0.011, 0.005, finger_top / 2],
                               pos=[0, side * (housing + 0.005), finger_top / 2], rgba=[0.25, 0.25, 0.28, 1],
                               mass=0.08))
        # Sensor frame: x along the approach (tool z), z out of the gel towards the centre.
        z_axis = np.array([0.0, -side, 0.0])
        x_axis = np.array([0.0, 0.0, 1.0])
        rotation = np.column_stack([x_axis, np.cross(z_axis, x_axis), z_axis])
        attach_gelsight_pad(body, pad, config.pad, pos=[0, 0, config.finger_length],
                            quat=_quat_from_matrix(rotation))
        _stiffen(spec.geom(f"{pad}_housing"))
        actuator = spec.add_actuator(name=finger, target=finger, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_position(kp=config.finger_kp)
        actuator.ctrlrange = list(config.finger_range)
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.forcerange = [-config.grip_force, config.grip_force]
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE


def add_robot(spec: mujoco.MjSpec, config: RobotConfig | None = None, base_pos=(0.0, 0.0, 0.0)) -> None:
    """Add the UR5, its gripper, pads and actuators (arm servos named after ``JOINTS``,
    finger servos after ``FINGERS``) to ``spec``; the base sits at ``base_pos`` (3,) m.
    Joint ranges are in rad: ``spec.compiler.degree`` must be False."""
    if spec.compiler.degree:
        raise ValueError("spec: expected an MjSpec with compiler.degree = False (ranges in rad)")
    config = config or RobotConfig()
    flange = _add_arm(spec, config, base_pos)
    for i, name in enumerate(JOINTS):
        actuator = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_position(kp=config.kp[i], kv=config.damping[i])
        actuator.ctrlrange = list(UR5_RANGE[i])
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.forcerange = [-config.torque_limit[i], config.torque_limit[i]]
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    _add_gripper(spec, flange, config)
    # The shoulder turns on the base bolted to the table: its capsule's lower cap is inside it.
    spec.add_exclude(bodyname1="world", bodyname2=f"{JOINTS[0]}_link")

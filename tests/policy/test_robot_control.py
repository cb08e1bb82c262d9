"""The UR5 model against its DH kinematics, the DLS controller, and action validation."""

import mujoco
import numpy as np
import pytest

from policy.envs.base import HOME_POS, HOME_QUAT
from policy.envs.control import ACTION_DIM, rotation_error, validate_action
from policy.envs.robot import FLANGE, JOINTS, UR5_A, UR5_ALPHA, UR5_D, RobotConfig
from policy.envs.tasks import LiftEnv


def dh_forward(q) -> np.ndarray:
    """(4, 4) base_from_flange by the textbook product Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    pose = np.eye(4)
    for theta, d, a, alpha in zip(q, UR5_D, UR5_A, UR5_ALPHA):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        pose = pose @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                                [0, sa, ca, d], [0, 0, 0, 1]])
    return pose


@pytest.fixture(scope="module")
def env():
    return LiftEnv(obs_mode="state")


def test_flange_pose_matches_the_dh_product(env):
    # The MJCF is built link by link from the same parameters; an independent matrix product
    # must agree to rounding at any joint vector.
    data = mujoco.MjData(env.model)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, size=6)
        data.qpos[[env.model.joint(n).qposadr[0] for n in JOINTS]] = q
        mujoco.mj_kinematics(env.model, data)
        expected = dh_forward(q)
        np.testing.assert_allclose(data.body(FLANGE).xpos, expected[:3, 3], atol=1e-9)
        np.testing.assert_allclose(data.body(FLANGE).xmat.reshape(3, 3), expected[:3, :3], atol=1e-9)


def test_home_pose_points_the_gripper_down(env):
    env.reset(seed=0)
    position, rotation = env.tcp_pose()
    np.testing.assert_allclose(position, [0.45, 0.0, 0.25], atol=2e-3)
    np.testing.assert_allclose(rotation[:, 2], [0, 0, -1], atol=1e-2)


def test_translation_actions_reach_one_centimetre_per_step_and_stop_on_the_spot(env):
    # At |a| = 1 the TCP settles at max_translation (1 cm) per step along the action's
    # direction, after speeding up over a few steps (the free lead); zero actions stop it
    # within a few millimetres.
    env.reset(seed=0)
    action = np.zeros(ACTION_DIM)
    action[0], action[1] = 1.0, -0.5
    positions = []
    for _ in range(20):
        env.step(action)
        positions.append(env.tcp_pose()[0])
    steps = np.diff(positions, axis=0)
    direction = np.array([1.0, -0.5, 0.0]) / np.linalg.norm([1.0, -0.5, 0.0])
    assert np.linalg.norm(steps[0]) < 0.005  # it does not jump to full speed
    np.testing.assert_allclose(steps[-5:], np.tile(0.01 * direction, (5, 1)), atol=5e-4)
    target = env.controller.target_pos.copy()
    for _ in range(15):
        env.step(np.zeros(ACTION_DIM))
    stop = env.tcp_pose()[0]
    assert np.linalg.norm(stop - target) < 0.006
    assert np.linalg.norm(stop - positions[-1]) < 0.02  # no run-on: at most two steps' travel


def test_yaw_action_turns_the_tool_about_world_z(env):
    env.reset(seed=0)
    action = np.zeros(ACTION_DIM)
    action[3] = 1.0
    yaws = []
    for _ in range(12):
        env.step(action)
        _, rotation = env.tcp_pose()
        yaws.append(np.arctan2(rotation[1, 0], rotation[0, 0]))
    np.testing.assert_allclose(np.diff(yaws)[-4:], 0.05, atol=3e-3)  # max_rotation per step
    np.testing.assert_allclose(rotation[:, 2], [0, 0, -1], atol=1e-2)  # yaw only: still pointing down


def test_rotation_error_is_the_axis_angle_between_quaternions():
    target = np.empty(4)
    mujoco.mju_axisAngle2Quat(target, np.array([0.0, 1.0, 0.0]), 0.3)
    np.testing.assert_allclose(rotation_error(target, np.array([1.0, 0, 0, 0])), [0, 0.3, 0], atol=1e-12)


@pytest.mark.parametrize("bad", [np.zeros(7), np.zeros((5, 1)), [0, 0, 0, np.nan, 0], "forward"])
def test_invalid_actions_name_the_argument(env, bad):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)
    with pytest.raises(ValueError, match="action"):
        validate_action(bad)


def test_out_of_range_actions_are_clipped():
    np.testing.assert_array_equal(validate_action([2, -3, 0, 0.5, 1]), [1, -1, 0, 0.5, 1])


def test_bad_control_settings_name_the_field():
    from policy.envs.control import ControlConfig

    with pytest.raises(ValueError, match="substeps"):
        ControlConfig(substeps=0)
    with pytest.raises(ValueError, match="timestep"):
        ControlConfig(timestep=-0.002)
    with pytest.raises(ValueError, match="workspace_low"):
        ControlConfig(workspace_low=(1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="max_lead"):
        ControlConfig(max_lead=0.0)
    with pytest.raises(ValueError, match="reach_centre"):
        ControlConfig(reach_centre=(0.0, np.nan, 0.0))


@pytest.mark.parametrize("field, value, expected", [
    ("kp", (8000.0,) * 5, "kp: expected 6 positive"),
    ("damping", (250.0, 250.0, -1.0, 40.0, 40.0, 40.0), "damping: expected 6 positive"),
    ("torque_limit", "strong", "torque_limit: expected 6 positive"),
    ("finger_range", (0.045, 0.001), r"finger_range: expected \(min, max\) m with 0 <= min < max"),
    ("finger_range", (0.001,), "finger_range"),
    ("grip_force", 0.0, "grip_force: expected a positive finite number"),
    ("finger_damping", np.inf, "finger_damping"),
    ("palm_depth", True, "palm_depth"),
    ("pad", None, "pad: expected a GelSightPadConfig"),
])
def test_bad_robot_settings_name_the_field_the_range_and_the_value(field, value, expected):
    with pytest.raises(ValueError, match=expected) as error:
        RobotConfig(**{field: value})
    assert repr(value)[:10] in str(error.value) or field == "pad"


def test_the_reach_ball_holds_what_the_arm_reaches_pointing_down(env):
    # Every target the workspace lets through (box and reach ball) is reached by the inverse
    # kinematics moving there continuously from home, with the tool pointing down; the box
    # corner the ball cuts off is not.
    config = env.control_config
    controller = env.controller
    low, high = np.array(config.workspace_low), np.array(config.workspace_high)
    for corner in [(high[0], high[1], low[2]), (high[0], low[1], high[2]), (low[0], high[1], high[2]),
                   (0.6, 0.0, high[2]), (high[0], 0.0, 0.1)]:
        target = controller._in_workspace(np.array(corner))
        q = env.home_q
        for fraction in np.linspace(0.0, 1.0, 60):  # a straight path from home, as the actions take it
            waypoint = (1 - fraction) * np.array(HOME_POS) + fraction * target
            q = controller.solve(q, waypoint, np.array(HOME_QUAT), 20)
        position, quat = controller.tcp_pose(q)
        np.testing.assert_allclose(position, target, atol=1e-3)
        np.testing.assert_allclose(rotation_error(np.array(HOME_QUAT), quat), 0.0, atol=1e-3)
    assert np.linalg.norm(controller._in_workspace(high) - high) > 0.05  # the far top corner is cut off

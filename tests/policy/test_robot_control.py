"""The UR5 model against its DH kinematics, the DLS controller, and action validation."""

import mujoco
import numpy as np
import pytest

from policy.envs.control import ACTION_DIM, rotation_error, validate_action
from policy.envs.robot import FLANGE, JOINTS, UR5_A, UR5_ALPHA, UR5_D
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


def test_translation_actions_move_the_tcp_by_one_centimetre_per_step(env):
    env.reset(seed=0)
    start, _ = env.tcp_pose()
    action = np.zeros(ACTION_DIM)
    action[0], action[1] = 1.0, -0.5
    for _ in range(10):
        env.step(action)
    for _ in range(15):  # let the servos catch up with the target
        env.step(np.zeros(ACTION_DIM))
    moved = env.tcp_pose()[0] - start
    np.testing.assert_allclose(moved, [0.10, -0.05, 0.0], atol=4e-3)


def test_yaw_action_turns_the_tool_about_world_z(env):
    env.reset(seed=0)
    _, before = env.tcp_pose()
    action = np.zeros(ACTION_DIM)
    action[5] = 1.0
    for _ in range(6):
        env.step(action)
    for _ in range(15):
        env.step(np.zeros(ACTION_DIM))
    _, after = env.tcp_pose()
    turn = np.arctan2(after[1, 0], after[0, 0]) - np.arctan2(before[1, 0], before[0, 0])
    assert turn == pytest.approx(0.3, abs=0.01)
    np.testing.assert_allclose(after[:, 2], [0, 0, -1], atol=1e-2)  # yaw only: still pointing down


def test_rotation_error_is_the_axis_angle_between_quaternions():
    target = np.empty(4)
    mujoco.mju_axisAngle2Quat(target, np.array([0.0, 1.0, 0.0]), 0.3)
    np.testing.assert_allclose(rotation_error(target, np.array([1.0, 0, 0, 0])), [0, 0.3, 0], atol=1e-12)


@pytest.mark.parametrize("bad", [np.zeros(6), np.zeros((7, 1)), [0, 0, 0, np.nan, 0, 0, 0], "forward"])
def test_invalid_actions_name_the_argument(env, bad):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)
    with pytest.raises(ValueError, match="action"):
        validate_action(bad)


def test_out_of_range_actions_are_clipped():
    np.testing.assert_array_equal(validate_action([2, -3, 0, 0, 0, 0, 1]), [1, -1, 0, 0, 0, 0, 1])


def test_bad_control_settings_name_the_field():
    from policy.envs.control import ControlConfig

    with pytest.raises(ValueError, match="substeps"):
        ControlConfig(substeps=0)
    with pytest.raises(ValueError, match="timestep"):
        ControlConfig(timestep=-0.002)
    with pytest.raises(ValueError, match="workspace_low"):
        ControlConfig(workspace_low=(1.0, 0.0, 0.0))

"""The four registered tasks: spaces, seeding, start states, scripted success, tactile contact, clouds."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from policy.envs import TASKS, env_id, scripted_policy
from policy.envs.base import CONTACT_FORCE, PROPRIO_DIM, STATE, STATE_DIM
from policy.envs.cloud import CloudConfig
from policy.envs.fixtures import FIXTURE_TOP, GOAL_TABLE_HEIGHT, HANDLE_RADIUS
from policy.envs.robot import FINGERS, PADS
from policy.envs.tasks import PLACE_TOLERANCE, REST_SPEED
from tactile import TactileReading

ALL_TASKS = sorted(TASKS)
SCRIPTED_EPISODES = 10
# The scripted controllers succeed in 50 of 50 seeded episodes of every task (measured by
# ``python bench/bench_envs.py --scripted 50``); 9 of 10 leaves room for one unlucky seed
# while still failing a controller or a task that works only most of the time.
SCRIPTED_THRESHOLD = 9


@pytest.fixture(scope="module")
def state_envs():
    return {task: gym.make(env_id(task), obs_mode="state") for task in ALL_TASKS}


@pytest.fixture(scope="module")
def full_episodes():
    """One scripted full-observation episode per task: (env, observations, infos, rewards,
    readings), observation, info and the pads' readings 0 being the reset's."""
    episodes = {}
    for task in ALL_TASKS:
        env = gym.make(env_id(task))
        policy = scripted_policy(env)
        obs, info = env.reset(seed=3)
        observations, infos, rewards, readings = [obs], [info], [], [env.unwrapped.readings]
        done = False
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            observations.append(obs)
            infos.append(info)
            rewards.append(reward)
            readings.append(env.unwrapped.readings)
            done = terminated or truncated
        episodes[task] = (env, observations, infos, rewards, readings)
    return episodes


def rollout(env, seed, steps):
    obs, _ = env.reset(seed=seed)
    policy = scripted_policy(env)
    states, rewards = [obs["state"]], []
    for _ in range(steps):
        obs, reward, *_ = env.step(policy(obs))
        states.append(obs["state"])
        rewards.append(reward)
    return np.array(states), np.array(rewards)


def test_every_task_is_registered():
    assert all(env_id(task) in gym.registry for task in ALL_TASKS)
    with pytest.raises(ValueError, match="task"):
        env_id("Juggle")


@pytest.mark.parametrize("task", ALL_TASKS)
def test_spaces_and_observations_agree(task, full_episodes):
    env, observations, infos, _, readings = full_episodes[task]
    assert env.action_space.shape == (5,)
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    space = env.observation_space
    assert space["state"].shape == (STATE_DIM,) and space["proprio"].shape == (PROPRIO_DIM,)
    assert space["cloud"].shape == (8192, 3) and space["tactile_points"].shape == (2, 64, 3)
    for obs in (observations[0], observations[-1]):
        assert space.contains(obs)
        np.testing.assert_array_equal(obs["proprio"], obs["state"][:PROPRIO_DIM])
    assert all(set(info) == {"is_success"} for info in infos)
    assert all(len(pads) == 2 and all(isinstance(r, TactileReading) for r in pads) for pads in readings)


@pytest.mark.parametrize("task", ALL_TASKS)
def test_identical_seeds_give_identical_rollouts(task, state_envs):
    env = state_envs[task]
    first, rewards = rollout(env, 11, 25)
    second, rewards_again = rollout(env, 11, 25)
    np.testing.assert_array_equal(first, second)
    np.testing.assert_array_equal(rewards, rewards_again)
    other, _ = rollout(env, 12, 0)
    assert not np.allclose(other[0], first[0])  # another seed places the object elsewhere


@pytest.mark.parametrize("task", ALL_TASKS)
def test_nothing_starts_in_collision(task, state_envs):
    env = state_envs[task]
    task_env = env.unwrapped
    model = task_env.model
    robot_bodies = {model.body(name).id for name in FINGERS + PADS} | {model.body("flange").id}
    for seed in range(5):
        env.reset(seed=seed)
        data = task_env.data
        for contact in data.contact[:data.ncon]:
            bodies = {model.geom_bodyid[contact.geom1], model.geom_bodyid[contact.geom2]}
            assert not bodies & robot_bodies, "the gripper touches something at reset"
            assert contact.dist > -1e-3, "interpenetration deeper than 1 mm at reset"
        if hasattr(task_env, "object_contacts"):
            assert set(task_env.object_contacts()) <= {"table"}
        assert np.all(task_env.pad_forces() == 0)


def _yaw(quat) -> float:
    """rad, the rotation about world z of a yaw-only (w, x, y, z) quaternion."""
    return float(2 * np.arctan2(quat[3], quat[0]))


@pytest.mark.parametrize("task", ALL_TASKS)
def test_poses_are_randomised_over_the_issue_ranges(task, state_envs):
    # Issue 5: about +-0.15 m in x and y and +-0.785 rad in yaw. Free objects: their settled
    # origin and yaw about the placement centre. Fixtures: their handle's grasp point about
    # the centre, and their yaw about the facing towards the robot base (fixture -x).
    env = state_envs[task]
    task_env = env.unwrapped
    centre = np.asarray(task_env.placement.centre)
    offsets, yaws = [], []
    for seed in range(40):
        obs, _ = env.reset(seed=seed)
        if hasattr(task_env, "object_contacts"):
            offsets.append(obs["state"][STATE["object_pos"]][:2] - centre)
            yaws.append(_yaw(task_env.data.xquat[task_env._body]))
        else:
            handle = obs["state"][STATE["object_pos"]][:2]
            offsets.append(handle - centre)
            facing = np.arctan2(handle[1], handle[0])
            yaws.append((_yaw(task_env.model.body_quat[task_env._fixture]) - facing + np.pi) % (2 * np.pi) - np.pi)
    offsets, yaws = np.array(offsets), np.array(yaws)
    assert np.all(np.abs(offsets) <= 0.15 + 0.01) and np.all(np.abs(yaws) <= np.pi / 4 + 0.02)
    assert np.all(offsets.max(axis=0) - offsets.min(axis=0) > 0.22)  # of the 0.30 m span
    assert yaws.max() - yaws.min() > 1.2  # of the 1.57 rad span


@pytest.mark.parametrize("task", ["PullDrawer", "OpenDoor"])
def test_the_gripper_starts_above_the_fixtures(task, state_envs):
    # Wherever the fixture stands, the gripper at home is above its top, so no placement puts
    # the fixture through the gripper and the scripted approach starts clear of it.
    env = state_envs[task]
    task_env = env.unwrapped
    model, data = task_env.model, task_env.data

    def extent(bodies, sign):
        """m, highest (sign 1) or lowest (sign -1) point of the box geoms of ``bodies``."""
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies
                 and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX]
        return sign * max(sign * data.geom_xpos[g, 2] + np.abs(data.geom_xmat[g, 6:9]) @ model.geom_size[g]
                          for g in geoms)

    gripper = {model.body(name).id for name in FINGERS + ("flange",)}
    fixture = {task_env._fixture, task_env._moving}
    for seed in range(5):
        env.reset(seed=seed)
        top = extent(fixture, 1.0)
        assert top == pytest.approx(FIXTURE_TOP, abs=1e-9)
        assert extent(gripper, -1.0) > top + 0.02


@pytest.mark.parametrize("task", ALL_TASKS)
def test_scripted_controller_succeeds(task, state_envs):
    env = state_envs[task]
    policy = scripted_policy(env)
    wins = 0
    for seed in range(100, 100 + SCRIPTED_EPISODES):
        obs, info = env.reset(seed=seed)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy(obs))
            done = terminated or truncated
        wins += info["is_success"]
    assert wins >= SCRIPTED_THRESHOLD


@pytest.mark.parametrize("task", ALL_TASKS)
def test_tactile_contact_appears_on_both_pads_only_once_grasped(task, full_episodes):
    _, observations, infos, _, readings = full_episodes[task]
    assert infos[-1]["is_success"]
    both = [i for i, pads in enumerate(readings) if all(r.in_contact for r in pads)]
    assert both, "the pads never both touched during a successful episode"
    first = both[0]
    for pads in readings[:first]:  # before the grasp at most one pad touches, and only briefly
        assert sum(r.in_contact for r in pads) <= 1
    assert not any(r.in_contact for r in readings[0])
    assert np.all(observations[0]["tactile_mask"] == 0) and np.all(observations[0]["tactile_wrench"] == 0)
    held = -1 if task != "PickPlace" else both[-1]  # Pick and Place ends let go
    for reading in readings[held]:
        assert len(reading.points) > 0 and np.linalg.norm(reading.force) > CONTACT_FORCE
        assert reading.force[2] < 0  # the load pushes into the gel (sensor -z)
    final = observations[held]
    assert np.all(final["state"][STATE["pad_force"]] > CONTACT_FORCE)
    tactile_rows = final["cloud_features"][:, 1] == 1
    assert tactile_rows.sum() == final["tactile_mask"].sum() > 0
    assert np.all(final["cloud_mask"][tactile_rows] == 1)


@pytest.mark.parametrize("task", ALL_TASKS)
def test_tactile_points_lie_on_the_grasped_thing(task, full_episodes):
    _, observations, _, _, readings = full_episodes[task]
    held = max(i for i, pads in enumerate(readings) if all(r.in_contact for r in pads))
    grasped = observations[held]["state"][STATE["object_pos"]]
    for reading in readings[held]:
        distance = np.linalg.norm(reading.points_world() - grasped, axis=1)
        limit = 0.04 if task in ("Lift", "PickPlace") else HANDLE_RADIUS + 0.02
        assert np.all(distance < limit)


@pytest.mark.parametrize("task", ALL_TASKS)
def test_cloud_contains_points_of_the_object(task, full_episodes):
    env, observations, _, _, _ = full_episodes[task]
    obs = observations[0]
    visual = obs["cloud"][obs["cloud_features"][:, 0] == 1]
    assert len(visual) == 8192 - 128
    above_table = visual[:, 2] > 0.003
    near = np.linalg.norm(visual - obs["state"][STATE["object_pos"]], axis=1) < 0.05
    assert (near & above_table).sum() > 20, "the camera does not see the object or handle"
    # Enough distinct camera points that the fixed-size cloud does not repeat any.
    assert len(np.unique(visual, axis=0)) == len(visual)
    empty = obs["cloud_mask"] == 0
    assert empty.sum() == 128  # no contact at reset: every tactile slot is empty
    assert np.all(obs["cloud"][empty] == 0) and np.all(obs["cloud_features"][empty] == 0)
    crop = env.unwrapped.cloud_config
    assert np.all(visual >= crop.crop_low) and np.all(visual <= crop.crop_high)


def test_downsampled_cloud_configuration():
    env = gym.make(env_id("Lift"), cloud=CloudConfig.downsampled())
    obs, _ = env.reset(seed=0)
    assert obs["cloud"].shape == (2048, 3) and obs["cloud_mask"].sum() == 2048 - 32
    assert env.observation_space.contains(obs)


def test_the_pick_and_place_goal_is_where_the_camera_sees_the_goal_table():
    # The goal is a site, invisible to the camera's rays; the goal table moves with it, so the
    # student finds the goal where the cloud shows the table's top. Its top points' extent is
    # centred on the goal to within 5 mm (measured 0-3 mm at 512 camera points), and the goals
    # of different seeds lie centimetres apart, so a table left in place would fail this.
    # The students' cloud: 512 camera points above the table plane and 128 tactile slots.
    env = gym.make(env_id("PickPlace"), cloud=CloudConfig(num_points=640, crop_low=(0.15, -0.5, 0.005)))
    goals = []
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        goal = obs["state"][STATE["goal"]]
        visual = obs["cloud"][obs["cloud_features"][:, 0] == 1]
        top = visual[np.abs(visual[:, 2] - GOAL_TABLE_HEIGHT) < 0.003, :2]
        assert len(top) >= 30
        np.testing.assert_allclose((top.min(0) + top.max(0)) / 2, goal[:2], atol=5e-3)
        goals.append(goal[:2])
    assert np.ptp(np.array(goals), axis=0).min() > 0.02


def test_vector_environment_steps_in_lockstep():
    envs = gym.vector.SyncVectorEnv([lambda: gym.make(env_id("Lift"), obs_mode="state")] * 2)
    obs, _ = envs.reset(seed=[5, 5])
    np.testing.assert_array_equal(obs["state"][0], obs["state"][1])
    obs, rewards, terminated, truncated, infos = envs.step(np.zeros((2, 5)))
    assert obs["state"].shape == (2, STATE_DIM) and rewards.shape == (2,)
    assert "is_success" in infos
    envs.close()


def test_bad_configuration_names_the_argument():
    with pytest.raises(ValueError, match="obs_mode"):
        gym.make(env_id("Lift"), obs_mode="pixels")
    with pytest.raises(ValueError, match="object_name"):
        gym.make(env_id("Lift"), object_name="teapot")
    with pytest.raises(ValueError, match="num_tactile"):
        CloudConfig(num_tactile=7)
    with pytest.raises(ValueError, match="env"):
        scripted_policy(gym.make("CartPole-v1"))


@pytest.mark.parametrize("task", ALL_TASKS)
def test_reward_says_reach_grasp_progress_and_success(task, full_episodes):
    env, _, _, rewards, readings = full_episodes[task]
    # Shaping (reach <= 1, 0.5 per pad in contact, progress <= 2 only while both pads hold) / 4,
    # in [0, 1]; the succeeding step pays 1 for itself and each step left of the horizon.
    horizon = env.unwrapped.horizon
    assert horizon == TASKS[task][1] == env.spec.max_episode_steps
    assert rewards[0] < 0.25  # far from the grasp point, nothing touched
    both = next(i for i, pads in enumerate(readings) if all(r.in_contact for r in pads))
    assert max(rewards[:both - 1]) < 1.5 / 4
    assert all(0.0 <= r <= 1.0 for r in rewards[:-1]) and max(rewards[:-1]) > 0.75
    assert rewards[-1] == horizon - (len(rewards) - 1)


def test_skipping_the_rays_of_an_untouched_pad_reads_what_the_rays_would(state_envs):
    env = gym.make(env_id("Lift"))
    env.reset(seed=0)
    task = env.unwrapped
    for i, pad in enumerate(task.pads):
        cast = pad.read(task.data, np.random.default_rng(0))
        skipped = task._read_pad(i, np.random.default_rng(0))
        assert not cast.in_contact and not skipped.in_contact
        np.testing.assert_array_equal(cast.wrench, skipped.wrench)
        np.testing.assert_array_equal(cast.pose, skipped.pose)


@pytest.mark.parametrize("task", ALL_TASKS)
def test_success_means_the_tars_criterion(task, full_episodes):
    env, observations, infos, _, readings = full_episodes[task]
    start, final = observations[0]["state"], observations[-1]["state"]
    assert infos[-1]["is_success"] and not any(info["is_success"] for info in infos[:-1])
    obj = final[STATE["object_pos"]]
    if task == "Lift":
        assert obj[2] - start[STATE["object_pos"]][2] >= 0.10
    elif task == "PickPlace":
        goal = final[STATE["goal"]]
        assert np.linalg.norm(obj - goal) < PLACE_TOLERANCE and goal[2] > GOAL_TABLE_HEIGHT
        # Let go: no pad feels it, no part of the gripper touches it, and it rests.
        assert np.all(final[STATE["pad_force"]] < CONTACT_FORCE)
        assert not any(r.in_contact for r in readings[-1])
        assert not env.unwrapped.gripper_touching(env.unwrapped._body)
        assert np.linalg.norm(final[STATE["object_vel"]][:3]) < REST_SPEED
    elif task == "PullDrawer":
        assert final[STATE["articulation"]][0] >= 0.10 and start[STATE["articulation"]][0] < 0.01
    else:
        assert final[STATE["articulation"]][0] >= 0.2 and start[STATE["articulation"]][0] < 0.01


def _drive_until(env, policy, seed, condition, limit=250):
    """Run ``policy`` from a seeded reset until ``condition(state)`` holds (or ``limit`` steps);
    returns the last observation and whether an episode step succeeded on the way."""
    obs, _ = env.reset(seed=seed)
    for _ in range(limit):
        if condition(obs["state"]):
            return obs, False
        obs, _, terminated, _, info = env.step(policy(obs))
        if terminated:
            return obs, info["is_success"]
    raise AssertionError("the condition was never met")


def test_holding_the_object_on_or_above_the_goal_is_not_a_placement(state_envs):
    # The scripted controller carries the object over the goal and lowers it onto the goal
    # table; held there (gripper still closed), or 6 cm above the goal, it is not placed.
    env = state_envs["PickPlace"]
    task = env.unwrapped
    policy = scripted_policy(env)

    def held_on_goal(state):
        return (np.linalg.norm(state[STATE["object_pos"]] - state[STATE["goal"]]) < PLACE_TOLERANCE / 2
                and np.all(state[STATE["pad_force"]] > CONTACT_FORCE))

    def held_above_goal(state):
        offset = state[STATE["object_pos"]] - state[STATE["goal"]]
        return np.linalg.norm(offset[:2]) < 0.01 and offset[2] > 0.05

    for condition in (held_on_goal, held_above_goal):
        obs, succeeded = _drive_until(env, policy, 101, condition)
        assert not succeeded
        hold = np.array([0.0, 0.0, 0.0, 0.0, 1.0])  # stay, gripper closed
        for _ in range(40):
            obs, _, terminated, _, info = env.step(hold)
            assert not terminated and not info["is_success"]
        assert np.all(obs["state"][STATE["pad_force"]] > CONTACT_FORCE)  # still held, not dropped
    assert task._on_goal_table() is False  # above the goal it does not touch the table

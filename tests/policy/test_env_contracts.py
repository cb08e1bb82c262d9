"""The environments against external checkers, and a seed fixing an episode whatever the
observation mode."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

from policy.envs import TASKS, env_id, scripted_policy

ALL_TASKS = sorted(TASKS)


@pytest.mark.parametrize("obs_mode", ["state", "full"])
@pytest.mark.parametrize("task", ALL_TASKS)
def test_gymnasium_and_stable_baselines_checkers_accept_the_task(task, obs_mode):
    from gymnasium.utils.env_checker import check_env as gymnasium_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make(env_id(task), obs_mode=obs_mode).unwrapped
    with warnings.catch_warnings():
        # Unbounded Box entries (positions, velocities, forces) and the cloud's (N, 3) shape are
        # what they are; both checkers only warn about them.
        warnings.simplefilter("ignore")
        gymnasium_check(env, skip_render_check=True)
        sb3_check(env, warn=True)


def _episode_states(env, seeds, steps):
    """The privileged states of the reset and ``steps`` scripted steps after each reset
    (``None`` in ``seeds``: an unseeded reset)."""
    policy = scripted_policy(env)
    states = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        states.append(obs["state"])
        for _ in range(steps):
            obs, *_ = env.step(policy(obs))
            states.append(obs["state"])
    return np.array(states)


@pytest.mark.parametrize("task", ALL_TASKS)
def test_a_seed_fixes_the_episode_whatever_the_observation_mode(task):
    # The full mode draws sensor noise (tactile contact points, the cloud's sampling) from its
    # own stream, so placements, goals and physics follow the seed alone, also on unseeded
    # resets after a seeded one.
    seeds = [4, None, None, 9, None]
    state = _episode_states(gym.make(env_id(task), obs_mode="state"), seeds, 30)
    full = _episode_states(gym.make(env_id(task), obs_mode="full"), seeds, 30)
    np.testing.assert_array_equal(state, full)
    starts = state[::31]
    assert len({tuple(s) for s in starts}) == len(seeds)  # each reset placed the scene anew


def test_the_sensor_noise_is_seeded_too():
    env = gym.make(env_id("Lift"))
    first, _ = env.reset(seed=2)
    again, _ = env.reset(seed=2)
    other, _ = env.reset(seed=3)
    np.testing.assert_array_equal(first["cloud"], again["cloud"])
    assert not np.array_equal(first["cloud"], other["cloud"])

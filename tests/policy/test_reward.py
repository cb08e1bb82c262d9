"""The reward cannot be gamed: succeeding beats holding just short of success, discounted or not.

For each task the scripted controller is driven until just before success and then holds
there (the TCP servoed back to where it was when the hold began, gripper closed) for the rest
of the horizon; its return must lose to the scripted controller's own successful episode,
undiscounted and discounted at 0.99.
"""

import gymnasium as gym
import numpy as np
import pytest

from policy.envs import TASKS, env_id, scripted_policy
from policy.envs.base import STATE
from policy.envs.tasks import DOOR_OPENING, DRAWER_OPENING, LIFT_HEIGHT, PLACE_TOLERANCE

GAMMA = 0.99
HOLD_GAIN = 50.0  # action per m of TCP error while holding
SEEDS = (0, 1)


def _lifted(state) -> float:
    """m, the object's height above its resting height."""
    return state[STATE["object_pos"]][2] - state[STATE["goal"]][2] + LIFT_HEIGHT


def _over_goal(state) -> float:
    """m, the object's height above the goal once it is over it (inf before)."""
    offset = state[STATE["object_pos"]] - state[STATE["goal"]]
    return offset[2] if np.linalg.norm(offset[:2]) < 0.01 else np.inf


def _tcp(state) -> np.ndarray:
    return state[STATE["tcp_pos"]].copy()


def _raised_by(height):
    """Anchor: the TCP moved up or down so that the lifted object sits ``height`` above its rest."""
    return lambda state: _tcp(state) + [0.0, 0.0, height - _lifted(state)]


def _over_goal_by(height):
    """Anchor: the TCP moved so that the carried object sits ``height`` above the goal."""
    return lambda state: _tcp(state) + [0.0, 0.0, height - _over_goal(state)]


# task -> [(variant, when the hold begins, where the TCP is then held)]; the hold begins a
# little early and the anchor is corrected, as an arm moving at full speed cannot stop dead.
HOLD_SHORT = {
    "Lift": [("held at 9 cm", lambda s: _lifted(s) >= 0.06, _raised_by(0.09)),
             ("held at 5 cm", lambda s: _lifted(s) >= 0.03, _raised_by(0.05))],
    "PickPlace": [("held 6 cm above the goal", lambda s: _over_goal(s) < 0.07, _over_goal_by(0.06)),
                  ("held 2 cm above the goal", lambda s: _over_goal(s) < 0.04, _over_goal_by(0.02)),
                  ("held on the goal, not let go",
                   lambda s: np.linalg.norm(s[STATE["object_pos"]] - s[STATE["goal"]]) < PLACE_TOLERANCE / 2, _tcp)],
    "PullDrawer": [("held at 9 cm open", lambda s: s[STATE["articulation"]][0] >= DRAWER_OPENING - 0.015, _tcp)],
    "OpenDoor": [("held at 0.18 rad open", lambda s: s[STATE["articulation"]][0] >= DOOR_OPENING - 0.03, _tcp)],
}


def returns(rewards) -> tuple[float, float]:
    """(undiscounted, discounted at GAMMA) return of a reward sequence."""
    rewards = np.asarray(rewards, dtype=np.float64)
    return float(rewards.sum()), float(rewards @ GAMMA ** np.arange(len(rewards)))


def scripted_episode(env, seed):
    """Rewards and success of the scripted controller's episode."""
    policy = scripted_policy(env)
    obs, _ = env.reset(seed=seed)
    rewards, done, info = [], False, {}
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        rewards.append(reward)
        done = terminated or truncated
    return rewards, info["is_success"]


def hold(state, anchor) -> np.ndarray:
    """(5,) action: the TCP back to ``anchor`` (3,) m, no turn, gripper closed."""
    move = np.clip(HOLD_GAIN * (anchor - state[STATE["tcp_pos"]]), -1.0, 1.0)
    return np.array([*move, 0.0, 1.0])


def hold_short_episode(env, seed, start_hold, anchor_of):
    """Rewards of the scripted controller until ``start_hold(state)``, then of holding the TCP
    at ``anchor_of(state)`` until the time limit; also whether the hold began and whether the
    episode succeeded."""
    policy = scripted_policy(env)
    obs, _ = env.reset(seed=seed)
    rewards, anchor, done, info = [], None, False, {}
    while not done:
        if anchor is None and start_hold(obs["state"]):
            anchor = anchor_of(obs["state"])
        action = policy(obs) if anchor is None else hold(obs["state"], anchor)
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(reward)
        done = terminated or truncated
    return rewards, anchor is not None, info["is_success"]


@pytest.mark.parametrize("task", sorted(TASKS))
def test_succeeding_beats_holding_just_short(task):
    env = gym.make(env_id(task), obs_mode="state")
    for seed in SEEDS:
        success_rewards, succeeded = scripted_episode(env, seed)
        assert succeeded
        best = returns(success_rewards)
        for name, start_hold, anchor_of in HOLD_SHORT[task]:
            rewards, held, short_succeeded = hold_short_episode(env, seed, start_hold, anchor_of)
            assert held and not short_succeeded, f"{name}: the variant must hold short, not succeed"
            assert len(rewards) == TASKS[task][1]  # it collects shaping for the whole horizon
            held_return = returns(rewards)
            assert best[0] > held_return[0], f"{task} {name}: undiscounted {held_return[0]:.1f} >= {best[0]:.1f}"
            assert best[1] > held_return[1], f"{task} {name}: discounted {held_return[1]:.1f} >= {best[1]:.1f}"


@pytest.mark.parametrize("task", sorted(TASKS))
def test_each_step_pays_at_most_one_and_success_pays_the_rest_of_the_horizon(task):
    env = gym.make(env_id(task), obs_mode="state")
    rewards, succeeded = scripted_episode(env, 2)
    assert succeeded
    assert all(0.0 <= r <= 1.0 for r in rewards[:-1])
    assert rewards[-1] == TASKS[task][1] - (len(rewards) - 1)


def test_a_shorter_horizon_pays_a_success_less():
    # The horizon is the env's (passed at registration); made with another time limit and the
    # matching horizon, the same success pays for the steps left of that limit.
    long_env = gym.make(env_id("Lift"), obs_mode="state")
    short_env = gym.make(env_id("Lift"), obs_mode="state", max_episode_steps=100, horizon=100)
    long_rewards, _ = scripted_episode(long_env, 3)
    short_rewards, _ = scripted_episode(short_env, 3)
    assert len(long_rewards) == len(short_rewards)
    assert long_rewards[-1] - short_rewards[-1] == TASKS["Lift"][1] - 100
    with pytest.raises(ValueError, match="horizon"):
        gym.make(env_id("Lift"), horizon=0)

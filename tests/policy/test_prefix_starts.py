"""Teachers that learn to recover: episodes started by another policy (`policy.learn.starts`),
and a teacher run started from a trained teacher (`train_teacher(init=...)`)."""

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("mujoco")

import gymnasium as gym  # noqa: E402
import torch  # noqa: E402

from policy.learn.starts import PrefixStarts  # noqa: E402
from policy.learn.teacher import TeacherConfig, train_teacher  # noqa: E402


class Counter(gym.Env):
    """Observation: (resets, steps since reset); terminates on step ``ends_at`` of an episode
    when ``ends_at`` is set."""

    observation_space = gym.spaces.Box(0, np.inf, (2,), np.float64)
    action_space = gym.spaces.Box(-1, 1, (1,), np.float64)

    def __init__(self, ends_at=None):
        self.ends_at, self.resets, self.steps = ends_at, 0, 0

    def reset(self, *, seed=None, options=None):
        self.resets, self.steps = self.resets + 1, 0
        return np.array([self.resets, 0.0]), {}

    def step(self, action):
        self.steps += 1
        return np.array([self.resets, self.steps]), 0.0, self.steps == self.ends_at, False, {}


class Prefix:
    def __init__(self):
        self.resets, self.calls = 0, 0

    def reset(self):
        self.resets += 1

    def __call__(self, observation):
        self.calls += 1
        return np.zeros(1)


def test_a_prefix_acts_a_drawn_number_of_steps_that_a_resumed_run_draws_again():
    lengths = []
    env = PrefixStarts(Counter(), Prefix(), share=1.0, steps=9, seed=4)
    for _ in range(40):
        observation, _ = env.reset()
        assert observation[1] == env.last_prefix  # the hand-over comes after exactly the prefix's steps
        lengths.append(env.last_prefix)
    assert set(lengths) <= set(range(1, 10)) and len(set(lengths)) >= 6 and env.prefix.calls == sum(lengths)
    resumed = PrefixStarts(Counter(), Prefix(), share=1.0, steps=9, seed=4, episodes_started=25)
    assert [resumed.reset()[0][1] for _ in range(15)] == lengths[25:]
    other_seed = PrefixStarts(Counter(), Prefix(), share=1.0, steps=9, seed=5)
    assert [other_seed.reset()[0][1] for _ in range(40)] != lengths


def test_the_share_of_episodes_with_a_prefix():
    env = PrefixStarts(Counter(), Prefix(), share=0.3, steps=5, seed=0)
    with_prefix = [env.reset()[0][1] > 0 for _ in range(2000)]
    assert abs(np.mean(with_prefix) - 0.3) < 0.04
    never = PrefixStarts(Counter(), Prefix(), share=0.0, steps=5)
    assert all(never.reset()[0][1] == 0 for _ in range(50)) and never.prefix.calls == 0
    for share, steps, match in ((1.5, 5, "share"), (0.5, 0, "steps")):
        with pytest.raises(ValueError, match=match):
            PrefixStarts(Counter(), Prefix(), share=share, steps=steps)


def test_a_prefix_that_ends_the_episode_hands_over_before_that_step():
    env = PrefixStarts(Counter(ends_at=3), Prefix(), share=1.0, steps=50, seed=1)
    for _ in range(20):
        observation, _ = env.reset()
        assert observation[1] == env.last_prefix and env.last_prefix <= 2  # never the ending step
    assert env.prefix.resets == env.env.resets  # the prefix policy restarts with every reset


def tiny(**changes):
    settings = dict(steps=200, eval_every=200, eval_episodes=1, demonstrations=2, learning_starts=100,
                    batch_size=32, hidden=(16, 16), buffer_size=2000, starts_steps=30)
    settings.update(changes)
    return TeacherConfig(**settings)


def test_a_run_from_a_trained_teacher_starts_from_its_networks_and_entropy(tmp_path):
    from stable_baselines3 import SAC

    first = tmp_path / "first"
    train_teacher("Lift", tiny(), first, progress=False)
    # No update happens before learning_starts: the model is the first teacher's, bit for bit.
    second = tmp_path / "second"
    train_teacher("Lift", tiny(learning_starts=1000), second, init=str(first), progress=False)
    old, new = SAC.load(first / "teacher.zip", device="cpu"), SAC.load(second / "teacher.zip", device="cpu")
    for a, b in zip(old.policy.state_dict().values(), new.policy.state_dict().values()):
        assert torch.equal(a, b)
    assert torch.equal(old.log_ent_coef, new.log_ent_coef) and old.log_ent_coef.item() != 0.0  # trained from log 1
    with pytest.raises(ValueError, match="hidden"):
        train_teacher("Lift", tiny(hidden=(32, 32)), tmp_path / "third", init=str(first), progress=False)
    with pytest.raises(ValueError, match="not a teacher folder"):
        train_teacher("Lift", tiny(), tmp_path / "fourth", init=str(tmp_path), progress=False)


def test_a_run_with_a_prefix_policy_scores_both_starts_and_resumes_only_with_it(tmp_path):
    out = tmp_path / "recover"
    state = train_teacher("Lift", tiny(), out, starts_from="scripted", progress=False)
    row = state["log"][-1]
    assert 0.0 <= row["eval_prefix_success"] <= 1.0 and 0 < state["prefixes_started"] <= state["episodes"]
    assert (out / "training.csv").read_text().splitlines()[0].endswith("eval_prefix_success")
    assert json.loads((out / "checkpoint" / "state.json").read_text())["starts_from"] == "scripted"
    assert json.loads((out / "config.json").read_text())["starts_from"] == "scripted"
    with pytest.raises(ValueError, match="starts_from"):
        train_teacher("Lift", tiny(steps=400), out, resume=True, starts_from="data/policies/Lift/teacher",
                      progress=False)
    state = train_teacher("Lift", tiny(steps=400), out, resume=True, progress=False)  # keeps its prefix policy
    assert state["steps"] == 400 and len(state["log"]) == 2 and "eval_prefix_success" in state["log"][-1]

"""The teacher's learning machinery: demonstration sampling, LayerNorm critics, seeded training
episodes, checkpoints that resume, and settings that are checked."""

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("mujoco")

import gymnasium as gym  # noqa: E402
import torch  # noqa: E402

from policy import seeds  # noqa: E402
from policy.learn.buffers import DemoMixReplayBuffer  # noqa: E402
from policy.learn.teacher import (SeededResets, TeacherConfig, build_model, learner_env, pretrain_actor,  # noqa: E402
                                  train_teacher)


def demonstrations(n=40, dim=3):
    rows = np.arange(n, dtype=np.float32)[:, None]
    return {"observations": -1 - np.repeat(rows, dim, axis=1), "next_observations": -2 - np.repeat(rows, dim, axis=1),
            "actions": np.zeros((n, 2), np.float32), "rewards": np.full(n, 7.0, np.float32),
            "dones": np.ones(n, np.float32), "timeouts": (rows[:, 0] % 2).astype(np.float32),
            "successes": np.array([True])}


def test_batches_draw_the_demonstration_share():
    space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
    actions = gym.spaces.Box(-1, 1, (2,), np.float32)
    buffer = DemoMixReplayBuffer(100, space, actions, device="cpu", demonstrations=demonstrations(),
                                 demo_fraction=0.25, seed=3)
    for k in range(50):  # online transitions: positive observations, reward 1, never done
        buffer.add(np.full((1, 3), k, np.float32), np.full((1, 3), k + 1, np.float32), np.zeros((1, 2)),
                   np.ones(1), np.zeros(1), [{}])
    batch = buffer.sample(64)
    from_demo = (batch.observations[:, 0] < 0).numpy()
    assert from_demo.sum() == 16 and from_demo[-16:].all()  # 25% of 64, after the online rows
    np.testing.assert_array_equal(batch.rewards[from_demo].numpy(), 7.0)
    np.testing.assert_array_equal(batch.rewards[~from_demo].numpy(), 1.0)
    # A demonstration cut by the time limit is not a terminal state (its value bootstraps).
    demo_rows = -1 - batch.observations[from_demo, 0].numpy()
    np.testing.assert_array_equal(batch.dones[from_demo, 0].numpy(), (demo_rows % 2 == 0).astype(np.float32))
    np.testing.assert_array_equal(batch.next_observations[from_demo, 0].numpy(), -2 - demo_rows)
    with pytest.raises(ValueError, match="demo_fraction"):
        DemoMixReplayBuffer(10, space, actions, device="cpu", demonstrations=demonstrations(), demo_fraction=1.0)


def test_layer_norm_critic_normalises_each_hidden_layer_and_survives_save_and_load(tmp_path):
    from stable_baselines3 import SAC

    from policy.networks.sac import LayerNormSACPolicy

    env = gym.make("Pendulum-v1")
    model = SAC(LayerNormSACPolicy, env, policy_kwargs={"net_arch": [32, 16]}, device="cpu", seed=0)
    for critic in (model.critic, model.critic_target):
        for q_net in critic.q_networks:
            norms = [m for m in q_net if isinstance(m, torch.nn.LayerNorm)]
            assert [n.normalized_shape for n in norms] == [(32,), (16,)]
    # The hidden activations after a LayerNorm have zero mean and unit variance per sample.
    q_net = model.critic.q_networks[0]
    inputs = torch.randn(8, 4) * 100
    hidden = q_net[1](q_net[0](inputs))
    torch.testing.assert_close(hidden.mean(1), torch.zeros(8), atol=1e-5, rtol=0)
    obs, action = torch.randn(5, 3), torch.rand(5, 1) * 2 - 1
    before = torch.cat(model.critic(obs, action), dim=1)
    model.save(tmp_path / "m.zip")
    loaded = SAC.load(tmp_path / "m.zip", device="cpu")
    torch.testing.assert_close(torch.cat(loaded.critic(obs, action), dim=1), before)


def test_training_episodes_use_the_teacher_seed_block():
    from policy.rollout.episodes import make_env

    env = SeededResets(make_env("Lift", "state"), run_seed=2, episodes_started=5)
    first, _ = env.reset(seed=0)  # the learner's seed is ignored
    reference, _ = make_env("Lift", "state").reset(seed=seeds.teacher_episode_seed(2, 5))
    np.testing.assert_array_equal(first["state"], reference["state"])
    evaluation, _ = make_env("Lift", "state").reset(seed=0)
    assert not np.array_equal(first["state"], evaluation["state"])
    assert env.episodes_started == 6 and seeds.teacher_episode_seed(2, 5) >= seeds.TRAINING_FLOOR
    with pytest.raises(ValueError, match="seed"):
        seeds.check_evaluation_seed(seeds.TRAINING_FLOOR - 5, 10)


def tiny(**changes):
    settings = dict(steps=400, eval_every=200, eval_episodes=1, demonstrations=2, learning_starts=100,
                    batch_size=32, hidden=(16, 16), buffer_size=2000)
    settings.update(changes)
    return TeacherConfig(**settings)


def test_a_run_checkpoints_resumes_and_refuses_to_overwrite(tmp_path):
    out = tmp_path / "run"
    state = train_teacher("Lift", tiny(steps=200), out, progress=False)
    assert state["steps"] == 200 and len(state["log"]) == 1
    for name in ("teacher.zip", "config.json", "training.csv", "learning_curve.png", "checkpoint/state.json"):
        assert (out / name).is_file(), name
    with pytest.raises(ValueError, match="already holds a teacher run"):
        train_teacher("Lift", tiny(), out, progress=False)
    with pytest.raises(ValueError, match=r"settings \['batch_size'\] differ"):
        train_teacher("Lift", tiny(batch_size=64), out, resume=True, progress=False)
    with pytest.raises(ValueError, match="task 'Lift'"):
        train_teacher("OpenDoor", tiny(), out, resume=True, progress=False)
    state = train_teacher("Lift", tiny(steps=400), out, resume=True, progress=False)
    assert state["steps"] == 400 and [row["steps"] for row in state["log"]] == [200, 400]
    assert state["episodes"] > 2  # the episode counter carried on across the resume
    lines = (out / "training.csv").read_text().splitlines()
    assert len(lines) == 3 and lines[0].startswith("steps,episodes")
    stored = json.loads((out / "config.json").read_text())
    assert stored["task"] == "Lift" and stored["config"]["hidden"] == [16, 16]


def test_relative_features_write_out_the_goal_and_grasp_offsets(tmp_path):
    from policy.envs.base import STATE, STATE_DIM
    from policy.learn.features import teacher_features
    from policy.policies import TeacherPolicy

    state = np.arange(STATE_DIM, dtype=np.float64)
    features = teacher_features(state, "relative")
    np.testing.assert_array_equal(features[:STATE_DIM], state)
    np.testing.assert_allclose(features[STATE_DIM:STATE_DIM + 3], state[STATE["goal"]] - state[STATE["object_pos"]])
    np.testing.assert_allclose(features[STATE_DIM + 3:], state[STATE["object_pos"]] - state[STATE["tcp_pos"]])
    with pytest.raises(ValueError, match="features"):
        teacher_features(state, "polar")
    out = tmp_path / "relative"
    train_teacher("Lift", tiny(steps=200, features="relative"), out, progress=False)
    teacher = TeacherPolicy(out)  # reads its features from config.json
    reference = json.loads((out / "reference.json").read_text())
    np.testing.assert_allclose(teacher({"state": np.array(reference["state"])}), reference["action"], atol=1e-5)


def test_behaviour_cloning_brings_the_actor_to_the_demonstrated_actions():
    from policy.learn.demonstrations import scripted_transitions

    config = tiny(bc_steps=1000, batch_size=64, hidden=(64, 64))
    demos = scripted_transitions("Lift", 3, 0.0, progress=False)
    model = build_model("Lift", config, learner_env("Lift", config), demos)
    observations = demos["observations"].astype(np.float32)

    def error():
        actions = model.predict(observations, deterministic=True)[0]
        return float(np.mean(np.abs(actions - demos["actions"])))

    before = error()
    pretrain_actor(model, demos, config.bc_steps, config.batch_size, seed=0)
    assert error() < 0.5 * before  # the actor moved halfway or more towards the scripted controller


def test_teacher_config_is_validated():
    for field, value in (("steps", 0), ("gamma", 1.0), ("demo_fraction", 1.0), ("hidden", ()), ("seed", 100),
                         ("bc_steps", -1), ("initial_entropy", 0.0)):
        with pytest.raises(ValueError, match=field):
            TeacherConfig(**{field: value})
    with pytest.raises(ValueError, match="demo_fraction"):
        TeacherConfig(demonstrations=0)  # 50/50 sampling needs demonstrations
    assert TeacherConfig(demonstrations=0, demo_fraction=0.0).demonstrations == 0

"""Training a SAC teacher on a task's privileged state (stable-baselines3), resumably.

Reads top to bottom: the environment seen by the learner (the flattened ``state``, episodes on
the teacher seed block, the success reward raised to ``success_reward``), the scripted demonstrations put beside the online replay (sampled
50/50, LayerNorm critics: RLPD's recipe for learning from demonstrations), then SB3's SAC,
trained in chunks between which the run evaluates itself on fixed seeds, logs, checkpoints
and keeps its best policy. A run stopped at any point resumes from its last checkpoint
(model, replay buffer, episode counter, log) and reaches the same total.

Output folder::

Why the learner's success reward differs from the environment's: SB3 bootstraps through the
time limit (a truncated episode is not terminal), and the state carries no clock, so to the
critic an episode that hovers just short of success earns its shaping, up to 1 a step, for
ever: up to ``1 / (1 - gamma)``, 100 at gamma 0.99. The environment's success pays
``horizon - t`` (right for episode returns), which is less than that for any success after
step ``horizon - 100``, and Lift's horizon is 120: measured, a teacher trained on it plateaued
near 60% success with its failures holding the object 7-9 cm up. The learner is paid
``success_reward`` (default ``2 / (1 - gamma)``) on the step that succeeds instead, twice what
any sequence of steps that do not succeed can be worth to it.

    teacher.zip          the best policy so far (SB3 SAC, no replay): what `TeacherPolicy` loads
    config.json          task, TeacherConfig, command, steps and wall time at the best policy
    reference.json       a stored state and the best policy's deterministic action on it (a test checks it)
    training.csv         one row per evaluation: steps, episodes, wall time, success rates, returns
    learning_curve.png   success against environment steps
    checkpoint/          model.zip, replay.pkl, state.json: what --resume needs (not shipped)
"""

from __future__ import annotations

import io
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np

from policy import seeds as seed_ranges
from policy.learn.features import FEATURES, feature_dim, teacher_features
from policy.learn.resume import check_only_steps_changed
from policy.learn.starts import PrefixStarts
from tactile.files import atomic_path, save_figure_atomic, write_bytes_atomic, write_csv_atomic, write_json_atomic

LOG_COLUMNS = ("steps", "episodes", "wall_s", "updates_per_s", "train_success", "eval_success",
               "eval_return", "eval_length", "eval_prefix_success")


@dataclass(frozen=True)
class TeacherConfig:
    """Hyper-parameters of a teacher run (saved with it).

    Attributes:
        steps: environment steps of online training (the run stops earlier once an evaluation
            reaches ``stop_success``).
        seed: seeds the learner and picks the block of training episode seeds.
        demonstrations: scripted episodes in the demonstration buffer (0: plain SAC).
        demo_noise: standard deviation of the action noise on every second demonstration.
        demo_fraction: share of every batch drawn from the demonstrations.
        learning_rate: Adam learning rate of actor, critics and entropy coefficient.
        batch_size: transitions per gradient step.
        gamma: discount factor.
        success_reward: reward the learner gets on the step that succeeds (0: ``2 / (1 - gamma)``).
        tau: Polyak coefficient of the target critics.
        hidden: widths of the hidden layers of the actor and of each critic.
        layer_norm: LayerNorm after each hidden layer of the critics.
        learning_starts: online steps collected before the first update.
        buffer_size: online transitions kept.
        eval_every: environment steps between evaluations (and checkpoints).
        eval_episodes: deterministic episodes per evaluation, on fixed seeds.
        stop_success: an evaluation success rate at which training stops (above 1: never).
        threads: torch CPU threads.
        bc_steps: behaviour-cloning steps of the actor on the demonstrations before online
            training (0: none; `pretrain_actor`).
        initial_entropy: the entropy coefficient's starting value (SB3 tunes it from there).
        features: what the networks read (`policy.learn.features`): ``state`` or ``relative``
            (the state with goal - object and object - TCP written out).
        starts_share: with a prefix policy (`train_teacher`'s ``starts_from``), the share of
            training episodes that start after it has acted (`policy.learn.starts`).
        starts_steps: the longest prefix, environment steps (each is drawn from 1..starts_steps).
    """

    steps: int = 150_000
    seed: int = 0
    demonstrations: int = 50
    demo_noise: float = 0.3
    demo_fraction: float = 0.5
    learning_rate: float = 3e-4
    batch_size: int = 256
    gamma: float = 0.99
    success_reward: float = 0.0
    tau: float = 0.005
    hidden: tuple = (256, 256)
    layer_norm: bool = True
    learning_starts: int = 1_000
    buffer_size: int = 300_000
    eval_every: int = 5_000
    eval_episodes: int = 30
    stop_success: float = 1.0
    threads: int = 1
    bc_steps: int = 0
    initial_entropy: float = 1.0
    features: str = field(default="state", metadata={"choices": FEATURES})
    starts_share: float = 0.5
    starts_steps: int = 120

    def __post_init__(self):
        for name in ("steps", "batch_size", "learning_starts", "buffer_size", "eval_every", "eval_episodes",
                     "threads", "starts_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name}: expected a positive integer, got {value!r}")
        if isinstance(self.demonstrations, bool) or not isinstance(self.demonstrations, int) or self.demonstrations < 0:
            raise ValueError(f"demonstrations: expected an integer >= 0, got {self.demonstrations!r}")
        if not 0 <= self.seed < 100:
            raise ValueError(f"seed: expected an integer in [0, 100) (each picks a seed block), got {self.seed!r}")
        if not 0.0 <= self.demo_fraction < 1.0 or (self.demonstrations == 0 and self.demo_fraction > 0):
            raise ValueError(f"demo_fraction: expected a share in [0, 1), 0 without demonstrations; got "
                             f"{self.demo_fraction!r} with {self.demonstrations} demonstrations")
        if not (self.learning_rate > 0 and 0 < self.gamma < 1 and 0 < self.tau <= 1 and self.demo_noise >= 0):
            raise ValueError(f"learning_rate > 0, 0 < gamma < 1, 0 < tau <= 1, demo_noise >= 0 expected; got "
                             f"{self.learning_rate!r}, {self.gamma!r}, {self.tau!r}, {self.demo_noise!r}")
        if not (np.isfinite(self.success_reward) and self.success_reward >= 0):
            raise ValueError(f"success_reward: expected a finite reward >= 0 (0: 2 / (1 - gamma)), got "
                             f"{self.success_reward!r}")
        if isinstance(self.bc_steps, bool) or not isinstance(self.bc_steps, int) or self.bc_steps < 0 or (
                self.bc_steps and not self.demonstrations):
            raise ValueError(f"bc_steps: expected an integer >= 0, and 0 without demonstrations; got "
                             f"{self.bc_steps!r} with {self.demonstrations} demonstrations")
        feature_dim(self.features)
        if not (np.isfinite(self.initial_entropy) and self.initial_entropy > 0):
            raise ValueError(f"initial_entropy: expected a coefficient > 0, got {self.initial_entropy!r}")
        if not 0.0 <= self.starts_share <= 1.0:
            raise ValueError(f"starts_share: expected a share in [0, 1], got {self.starts_share!r}")
        if not self.hidden or any(int(h) != h or h < 1 for h in self.hidden):
            raise ValueError(f"hidden: expected positive layer widths, got {self.hidden!r}")

    @property
    def learner_success_reward(self) -> float:
        """The reward the learner sees on a succeeding step."""
        return self.success_reward or 2.0 / (1.0 - self.gamma)

    @classmethod
    def from_dict(cls, data: dict) -> "TeacherConfig":
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


class StateObservation(gym.ObservationWrapper):
    """The privileged ``state`` as the teacher's networks read it (`policy.learn.features`), a
    float32 Box."""

    def __init__(self, env, features: str = "state"):
        super().__init__(env)
        self.features = features
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (feature_dim(features),), dtype=np.float32)

    def observation(self, observation):
        return teacher_features(observation["state"], self.features)


class SeededResets(gym.Wrapper):
    """Resets every episode with the next seed of a teacher run's block, whatever seed the
    learner asks for, so training episodes never meet the evaluation seeds."""

    def __init__(self, env, run_seed: int, episodes_started: int = 0):
        super().__init__(env)
        self.run_seed = run_seed
        self.episodes_started = episodes_started

    def reset(self, *, seed=None, options=None):
        episode_seed = seed_ranges.teacher_episode_seed(self.run_seed, self.episodes_started)
        self.episodes_started += 1
        return self.env.reset(seed=episode_seed, options=options)


class SuccessReward(gym.RewardWrapper):
    """Pays ``value`` on the step that succeeds (the environment's reward elsewhere)."""

    def __init__(self, env, value: float):
        super().__init__(env)
        self.value = value

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        return observation, self.value if info["is_success"] else reward, terminated, truncated, info


def learner_env(task: str, config: TeacherConfig, episodes_started: int = 0, starts_from: str | None = None,
                prefixes_started: int = 0):
    """The training environment: state mode (or the prefix policy's mode), seeded resets, a
    share of episodes started by ``starts_from`` (`policy.learn.starts`; ``prefixes_started``
    resets done by it before), the learner's success reward, flattened state, SB3's Monitor
    (whose episode returns are therefore the learner's)."""
    from stable_baselines3.common.monitor import Monitor

    env = SeededResets(_environment(task, starts_from), config.seed, episodes_started)
    if starts_from is not None:
        env = _with_prefix(env, starts_from, config.starts_share, config.starts_steps, config.seed, prefixes_started)
    return Monitor(StateObservation(SuccessReward(env, config.learner_success_reward), config.features))


def _environment(task: str, starts_from: str | None):
    """The task in state mode, or in the mode a prefix policy ``starts_from`` reads."""
    from policy.rollout.episodes import make_env

    if starts_from is not None:
        from policy.student.student import is_student_folder, student_environment

        if is_student_folder(starts_from):
            mode, options = student_environment(starts_from)
            return make_env(task, mode, **options)
    return make_env(task, "state")


def _with_prefix(env, starts_from: str, share: float, steps: int, seed: int, prefixes_started: int = 0):
    """``env`` wrapped in `PrefixStarts` with the policy ``starts_from`` loaded for it."""
    from policy.policies import load_policy

    return PrefixStarts(env, load_policy(starts_from, env.unwrapped), share, steps, seed, prefixes_started)


def evaluate_model(model, task: str, episodes: int, features: str = "state", starts_from: str | None = None,
                   starts_steps: int = 1) -> dict:
    """Deterministic episodes of ``model`` (reading ``features``) on the teacher-evaluation
    seeds: success rate, mean return and mean length (`policy.rollout.run_episode`, the
    environment's own reward). With ``starts_from``, every episode is handed to the model after
    that policy's first 1..``starts_steps`` steps (drawn per episode, the same for every model)."""
    from policy.rollout.episodes import run_episode

    def act(observation):
        return model.predict(teacher_features(observation["state"], features), deterministic=True)[0]

    env = _environment(task, starts_from)
    if starts_from is not None:
        env = _with_prefix(env, starts_from, 1.0, starts_steps, seed=0)
    runs = [run_episode(env, act, seed_ranges.TEACHER_EVALUATION + k, task, "training") for k in range(episodes)]
    env.close()
    return {"success": float(np.mean([e.success for e in runs])),
            "return": float(np.mean([e.discounted_return() for e in runs])),
            "length": float(np.mean([e.length for e in runs]))}


def build_model(task: str, config: TeacherConfig, env, demonstrations: dict | None):
    """A fresh SB3 SAC for ``env`` with ``config``'s settings (and the demonstration buffer)."""
    from stable_baselines3 import SAC
    from torch import nn

    from policy.learn.buffers import DemoMixReplayBuffer
    from policy.networks.sac import LayerNormSACPolicy

    buffer = {}
    if demonstrations is not None:
        buffer = {"replay_buffer_class": DemoMixReplayBuffer,
                  "replay_buffer_kwargs": {"demonstrations": demonstrations, "demo_fraction": config.demo_fraction,
                                           "seed": config.seed}}
    policy_class = LayerNormSACPolicy if config.layer_norm else "MlpPolicy"
    return SAC(policy_class, env, learning_rate=config.learning_rate, buffer_size=config.buffer_size,
               learning_starts=config.learning_starts, batch_size=config.batch_size, tau=config.tau,
               gamma=config.gamma, train_freq=1, gradient_steps=1, ent_coef=f"auto_{config.initial_entropy}",
               seed=config.seed,
               device="cpu", policy_kwargs={"net_arch": list(config.hidden), "activation_fn": nn.ReLU}, **buffer)


def pretrain_actor(model, demonstrations: dict | None, steps: int, batch_size: int, seed: int) -> None:
    """Behaviour cloning before online training: ``steps`` steps of the actor's own optimiser on
    the squashed Gaussian's negative log-likelihood of the demonstrated actions (clipped inside
    (-1, 1), where the tanh inverts), so the first online episodes already look like the
    scripted controller's. The critics start untrained either way."""
    import torch

    if not steps:
        return
    observations = torch.as_tensor(demonstrations["observations"], dtype=torch.float32)
    actions = torch.as_tensor(np.clip(demonstrations["actions"], -0.999, 0.999), dtype=torch.float32)
    rng = np.random.default_rng(seed)
    actor = model.actor
    actor.set_training_mode(True)
    for _ in range(steps):
        rows = torch.as_tensor(rng.integers(0, len(observations), size=batch_size))
        mean, log_std, _ = actor.get_action_dist_params(observations[rows])
        loss = -actor.action_dist.proba_distribution(mean, log_std).log_prob(actions[rows]).mean()
        actor.optimizer.zero_grad()
        loss.backward()
        actor.optimizer.step()
    actor.set_training_mode(False)


def _save_model(model, path: Path) -> None:
    """The model without its replay buffer or the buffer's settings (which hold the
    demonstrations: 9 MB for 100 PickPlace episodes); a resume reloads the buffer, demonstrations
    included, from ``replay.pkl``, and a loaded teacher gets a plain SB3 buffer it never fills."""
    buffer = io.BytesIO()
    model.save(buffer, exclude=["replay_buffer", "replay_buffer_class", "replay_buffer_kwargs"])
    write_bytes_atomic(path, buffer.getvalue())


def _save_checkpoint(model, directory: Path, state: dict) -> None:
    """Model, replay buffer and run state; state.json last, so a checkpoint without it is partial."""
    _save_model(model, directory / "model.zip")
    with atomic_path(directory / "replay.pkl") as temporary:
        model.save_replay_buffer(temporary)
    write_json_atomic(directory / "state.json", state)


def train_teacher(task: str, config: TeacherConfig, out, resume: bool = False, command: str = "",
                  progress: bool = True, init: str | None = None, starts_from: str | None = None) -> dict:
    """Train (or resume) a teacher for ``task`` into ``out``; returns the final state.

    Args:
        init: a teacher folder (or zip) whose actor, critics, entropy coefficient and optimisers
            start the run (same features and networks); the replay starts empty.
        starts_from: a policy (student folder, teacher, ``"scripted"``) that starts a share
            ``config.starts_share`` of the training episodes (`policy.learn.starts`); each
            evaluation then also scores the model handed every episode after that policy's
            first 1..``config.starts_steps`` steps, and the best policy is the one with the
            highest mean of the two success rates.

    Raises:
        ValueError: ``out`` holds a run and ``resume`` is False, or ``resume`` is True and there
            is no checkpoint, or the checkpoint's task or settings differ (``steps`` may grow), or
            an ``init`` or ``starts_from`` given to a resume is not the run's (left out, a resume
            keeps them); ``init`` is not a teacher of these features and networks.
    """
    import torch
    from stable_baselines3 import SAC

    from tactile.progress import progress_bar

    out = Path(out)
    checkpoint = out / "checkpoint"
    torch.set_num_threads(config.threads)
    if resume:
        state = _resumable_state(checkpoint, task, config)
        for key, given in (("init", init), ("starts_from", starts_from)):
            if given is not None and state.get(key) != given:
                raise ValueError(f"resume: the checkpoint in {str(checkpoint)!r} was started with {key} "
                                 f"{state.get(key)!r}, not {given!r}")
        starts_from = state.get("starts_from")  # a resume keeps the prefix policy it began with
        state.setdefault("resumed_with", []).append(command)
        env = learner_env(task, config, state["episodes"], starts_from, state.get("prefixes_started", 0))
        model = SAC.load(checkpoint / "model.zip", env=env, device="cpu")
        model.load_replay_buffer(checkpoint / "replay.pkl")
    else:
        if (checkpoint / "state.json").exists() or (out / "teacher.zip").exists():
            raise ValueError(f"out: {str(out)!r} already holds a teacher run; pass --resume to continue it "
                             "or choose another folder")
        demonstrations = None
        if config.demonstrations:
            demonstrations = _demonstrations(task, config, progress)
        env = learner_env(task, config, starts_from=starts_from)
        model = build_model(task, config, env, demonstrations)
        if init is not None:
            _start_from(model, init, config)
        bc_start = time.perf_counter()
        pretrain_actor(model, demonstrations, config.bc_steps, config.batch_size, config.seed)
        state = {"task": task, "config": asdict(config), "steps": 0, "episodes": 0, "wall_s": 0.0, "log": [],
                 "best": None, "command": command, "init": init, "starts_from": starts_from,
                 "demonstrations_success": None if demonstrations is None
                 else float(np.mean(demonstrations["successes"]))}
        state["wall_s"] = time.perf_counter() - bc_start
    bar = progress_bar(total=config.steps, initial=state["steps"], desc=f"{task} teacher", unit="step",
                       disable=not progress)
    while state["steps"] < config.steps:
        chunk = min(config.eval_every, config.steps - state["steps"])
        start, updates_before = time.perf_counter(), model._n_updates
        model.learn(total_timesteps=chunk, reset_num_timesteps=False, progress_bar=False)
        seconds = time.perf_counter() - start
        evaluation = evaluate_model(model, task, config.eval_episodes, config.features)
        if starts_from is not None:
            handed = evaluate_model(model, task, config.eval_episodes, config.features, starts_from,
                                    config.starts_steps)
            evaluation["prefix_success"] = handed["success"]
        state["wall_s"] += time.perf_counter() - start
        state["steps"] = int(model.num_timesteps)
        state["episodes"] = _episodes(env)
        state["prefixes_started"] = _wrapper(env, PrefixStarts).episodes_started if starts_from is not None else 0
        recent = [float(s) for s in model.ep_success_buffer]
        row = {"steps": state["steps"], "episodes": state["episodes"], "wall_s": round(state["wall_s"], 1),
               "updates_per_s": round((model._n_updates - updates_before) / max(seconds, 1e-9), 1),
               "train_success": round(float(np.mean(recent)), 3) if recent else 0.0,
               "eval_success": evaluation["success"], "eval_return": round(evaluation["return"], 3),
               "eval_length": evaluation["length"]}
        if "prefix_success" in evaluation:
            row["eval_prefix_success"] = evaluation["prefix_success"]
        state["log"].append(row)
        if state["best"] is None or (_score(row), row["eval_return"]) > (_score(state["best"]), state["best"]["eval_return"]):
            state["best"] = row
            _save_model(model, out / "teacher.zip")
            _write_config(out, task, config, state)
            _write_reference(out, task, model, config.features)
        _save_checkpoint(model, checkpoint, state)
        _write_log(out, state["log"], task)
        bar.update(chunk)
        bar.set_postfix(train=f"{row['train_success']:.2f}", eval=f"{row['eval_success']:.2f}",
                        ups=f"{row['updates_per_s']:.0f}")
        if evaluation["success"] >= config.stop_success:
            break
    bar.close()
    env.close()
    return state


def _score(row: dict) -> float:
    """What picks the best policy: the evaluation's success rate, averaged with the success
    after a prefix when the run has a prefix policy."""
    if "eval_prefix_success" in row:
        return 0.5 * (row["eval_success"] + row["eval_prefix_success"])
    return row["eval_success"]


def _wrapper(env, kind):
    """The ``kind`` wrapper under SB3's wrappers of the learner's environment."""
    inner = env
    while not isinstance(inner, kind):
        inner = inner.env
    return inner


def _episodes(env) -> int:
    """Episodes started by the learner's `SeededResets` under SB3's wrappers."""
    return _wrapper(env, SeededResets).episodes_started


def _start_from(model, init: str, config: TeacherConfig) -> None:
    """Load a trained teacher's networks, entropy coefficient and optimisers into ``model``."""
    path = Path(init)
    folder = path if path.is_dir() else path.parent
    zipped = path / "teacher.zip" if path.is_dir() else path
    try:
        trained = json.loads((folder / "config.json").read_text())["config"]
    except (OSError, json.JSONDecodeError, KeyError) as error:
        raise ValueError(f"init: {str(path)!r} is not a teacher folder with a config.json ({error})") from error
    for key in ("features", "hidden", "layer_norm"):
        mine = list(getattr(config, key)) if key == "hidden" else getattr(config, key)
        if trained.get(key, asdict(TeacherConfig())[key]) != mine:
            raise ValueError(f"init: the teacher in {str(path)!r} has {key} {trained.get(key)!r}, this run "
                             f"{mine!r}; they must match")
    from stable_baselines3.common.save_util import load_from_zip_file

    try:
        _, parameters, variables = load_from_zip_file(zipped, device="cpu")
        model.set_parameters(parameters, exact_match=True, device="cpu")
        for name, value in (variables or {}).items():  # the entropy coefficient's log
            getattr(model, name).data.copy_(value.data)
    except (OSError, RuntimeError, ValueError, KeyError, AttributeError) as error:
        raise ValueError(f"init: {str(zipped)!r} does not load into this run's networks ({error})") from error


def _demonstrations(task: str, config: TeacherConfig, progress: bool) -> dict:
    from policy.learn.demonstrations import scripted_transitions

    demonstrations = scripted_transitions(task, config.demonstrations, config.demo_noise, progress)
    for key in ("observations", "next_observations"):
        demonstrations[key] = teacher_features(demonstrations[key], config.features)
    succeeded = demonstrations["dones"] > 0  # episodes end early only on success
    demonstrations["rewards"][succeeded] = config.learner_success_reward
    if not demonstrations["successes"].any():
        raise ValueError(f"demonstrations: none of the {config.demonstrations} scripted {task} episodes "
                         "succeeded; the scripted controller or the task is broken")
    return demonstrations


def _resumable_state(checkpoint: Path, task: str, config: TeacherConfig) -> dict:
    try:
        state = json.loads((checkpoint / "state.json").read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"resume: no complete checkpoint in {str(checkpoint)!r} ({error})") from error
    if state["task"] != task:
        raise ValueError(f"resume: the checkpoint in {str(checkpoint)!r} is of task {state['task']!r}, not {task!r}")
    check_only_steps_changed(asdict(TeacherConfig.from_dict(state["config"])), asdict(config))
    state["config"] = asdict(config)
    return state


def _write_config(out: Path, task: str, config: TeacherConfig, state: dict) -> None:
    write_json_atomic(out / "config.json", {
        "format_version": 1, "kind": "sac_teacher", "task": task, "config": asdict(config),
        "command": state["command"], "resumed_with": state.get("resumed_with", []),
        "observation": f"privileged state (policy.envs.base.STATE_LAYOUT) as policy.learn.features "
                       f"{config.features!r}, float32",
        "best": state["best"], "demonstrations_success": state["demonstrations_success"],
        **{key: state[key] for key in ("init", "starts_from") if state.get(key) is not None}})


def _write_reference(out: Path, task: str, model, features: str) -> None:
    """The first state of evaluation episode 0 and the policy's deterministic action on it."""
    from policy.rollout.episodes import make_env

    observation, _ = make_env(task, "state").reset(seed=0)
    state = observation["state"].astype(np.float32)
    action, _ = model.predict(teacher_features(state, features), deterministic=True)
    write_json_atomic(out / "reference.json", {"task": task, "seed": 0, "state": state.tolist(),
                                               "action": np.asarray(action, dtype=float).tolist()})


def _write_log(out: Path, log: list, task: str) -> None:
    write_csv_atomic(out / "training.csv", LOG_COLUMNS, log)
    plot_learning_curve(out / "learning_curve.png", {"this run": log}, f"{task} teacher")


def plot_learning_curve(path: Path, runs: dict, title: str) -> Path:
    """Evaluation success (solid) and recent training-episode success (dotted) against steps,
    one colour per run (``runs``: label -> log rows)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    figure, axes = plt.subplots(figsize=(6, 3.6))
    for k, (label, log) in enumerate(runs.items()):
        steps = [row["steps"] / 1e3 for row in log]
        colour = f"C{k}"
        axes.plot(steps, [row["eval_success"] for row in log], "-o", color=colour, markersize=3,
                  label=f"{label}: evaluation")
        axes.plot(steps, [row["train_success"] for row in log], ":", color=colour, label=f"{label}: training episodes")
    axes.set_xlabel("environment steps (thousands)")
    axes.set_ylabel("success rate")
    axes.set_ylim(-0.03, 1.03)
    axes.set_title(title)
    axes.grid(alpha=0.3)
    axes.legend(fontsize=7, loc="lower right")
    try:
        return save_figure_atomic(figure, path, dpi=110, bbox_inches="tight")
    finally:
        plt.close(figure)

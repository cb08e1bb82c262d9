"""Distilling a teacher into the point-cloud student with DAgger and a replay buffer (resumable).

Reads top to bottom. One environment runs in full observation mode with the student's cloud.
At every step the teacher labels the visited state with its deterministic action (it reads the
privileged ``state``; the student never does), and the executed action is the teacher's with
probability ``beta``, else the student's. The student's inputs (`policy.student.inputs`, with
the frozen VTA's affordance when there is one) and the teacher's label go into a ring buffer;
once ``learning_starts`` samples are in, the student (`policy.networks.vtp`) takes one Adam step
on a uniform batch of the mixture's negative log-likelihood every ``update_every`` environment
steps. Every ``eval_every`` steps the student alone runs ``eval_episodes`` episodes on the
student-evaluation seeds; the best evaluation is kept. With ``ema_decay`` above 0 the student
evaluated and kept is an exponential moving average of the trained weights (the collecting
student stays the trained one), which smooths the policy's swings from one update to the next.
With ``downsample_episodes`` above 0 the student acts in that share of the collection episodes
on the DS test's 4x sparser cloud, and those samples are stored sparse: DAgger on the states a
DS student reaches.

Two schedules for ``beta``:

- ``tars``: the TARS code's cycle, beta = 0.6, 0.7, ..., 1.0 on successive updates: the teacher
  acts on 80% of the steps on average, for ever.
- ``decay``: beta falls linearly from 1 to 0 over ``beta_decay_steps`` environment steps and
  stays 0: the run ends with the student in control, visiting the states it will meet alone.

A run resumes from its checkpoint (network, optimiser, buffer, generators, counters, log); the
episode that was running when it stopped is not resumed: the next one starts. A run may also
start from a trained student's weights (``init``, a student folder with this run's network,
cloud, ablations and VTA): a fresh optimiser and an empty buffer, the network where that student
left it. And it may start with the samples of earlier runs (``aggregate``: run folders whose
checkpoints hold their buffers, labelled by the same teacher and VTA on the same cloud): DAgger's
aggregated dataset, the states that every earlier student visited, each labelled by the teacher.
Their samples come first in the buffer, which holds ``buffer_size`` samples more than they
number, so this run's own samples overwrite none of them within ``buffer_size`` steps.

Output folder::

    student.pt, config.json, vta/   the best student so far (`policy.student.student.StudentPolicy`)
    reference.json                  a stored observation's network inputs and the student's action on them
    training.csv                    one row per evaluation: steps, updates, wall time, beta, loss, success
    learning_curve.png              student success against DAgger steps
    checkpoint/                     state.pt, buffer.npz: what --resume needs (not shipped)
"""

from __future__ import annotations

import copy
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from policy import seeds as seed_ranges
from policy.learn.resume import check_only_steps_changed, same_source, same_teacher
from tactile.files import atomic_path, portable_path, write_csv_atomic, write_json_atomic, write_torch_atomic

LOG_COLUMNS = ("steps", "episodes", "updates", "wall_s", "beta", "loss", "train_success", "eval_success",
               "eval_return", "eval_length")
SEED_STRIDE = 1_000_000  # collection episodes per training seed


@dataclass(frozen=True)
class StudentConfig:
    """Settings of a DAgger run (saved with it).

    Attributes:
        steps: environment steps of DAgger collection.
        points: rows of the student cloud (`policy.student.inputs.student_cloud`).
        beta: ``decay`` (teacher share 1 -> 0, then the student alone) or ``tars`` (0.6-1.0 cycle).
        beta_decay_steps: environment steps over which ``decay`` brings beta to 0.
        buffer_size: samples kept (the oldest are overwritten).
        batch_size: samples per gradient step.
        learning_rate: Adam learning rate.
        update_every: environment steps per gradient step.
        learning_starts: samples collected before the first gradient step.
        eval_every: environment steps between evaluations (and checkpoints).
        eval_episodes: student episodes per evaluation, on fixed seeds.
        sample: the student samples from its mixture (else acts with the most likely mean).
        hidden: widths of the MLP after the cloud code and proprioception.
        components: Gaussians in the action mixture.
        scale_floor: smallest standard deviation of a mixture component (action units).
        seed: seeds the network, the coin flips, batches and the collection episode block.
        threads: torch CPU threads.
        modality_flags: points carry the [tactile, visual] one-hot (False: all read as visual; the
            VA and PN+MLP baselines).
        touch: the student reads the pads' contact points and forces (False: vision only).
        auxiliary_weight: weight of an auxiliary loss beside the mixture's: a head on the cloud
            code regresses the object's and the goal's positions relative to the TCP
            (`policy.student.inputs.auxiliary_targets`, privileged, read in training only; the
            student never acts on the targets). 0: off, as in the TARS code.
        auxiliary_input: the student also acts on its auxiliary head's estimate (an input of the
            MLP, computed from the cloud; needs auxiliary_weight > 0). Estimate, then act.
        downsample_share: share of each batch's samples that the student trains on as the DS
            test's 4x sparser cloud shows them (`policy.student.inputs.downsampled_mask`: the
            other rows emptied), so that the same weights serve both clouds. 0: off.
        downsample_episodes: share of collection episodes in which the student reads the DS
            test's 4x sparser cloud (`policy.student.inputs.thinned_observation`; its VTA reads
            the sparse cloud too): it acts on it, and its inputs are stored so, with the
            teacher's labels as ever. DAgger then labels the states a DS student reaches, where
            ``downsample_share`` only shows it sparse clouds of the full student's states. The
            kept student is still chosen on the full cloud's evaluations. 0: off.
        ema_decay: the evaluated and kept student is an exponential moving average of the
            trained weights, each update moving it ``1 - ema_decay`` of the way (after update u,
            at most ``u / (u + 9)``, so the start fades). 0: off (the trained weights themselves).
    """

    steps: int = 20_000
    points: int = 640
    beta: str = field(default="decay", metadata={"choices": ("decay", "tars")})
    beta_decay_steps: int = 5_000
    buffer_size: int = 20_000
    batch_size: int = 32
    learning_rate: float = 3e-4
    update_every: int = 1
    learning_starts: int = 1_000
    eval_every: int = 1_500
    eval_episodes: int = 20
    sample: bool = False
    hidden: tuple = (512, 512, 512)
    components: int = 8
    scale_floor: float = 0.02
    seed: int = 0
    threads: int = 1
    modality_flags: bool = True
    touch: bool = True
    auxiliary_weight: float = 0.0
    auxiliary_input: bool = False
    downsample_share: float = 0.0
    ema_decay: float = 0.0
    downsample_episodes: float = 0.0

    # Fields added after the paper's tables were first run, with the value that leaves a run as
    # it was: `definition` leaves them out at that value, so cached table cells keep their keys.
    ADDED_FIELDS = {"auxiliary_weight": 0.0, "auxiliary_input": False, "downsample_share": 0.0,
                    "ema_decay": 0.0, "downsample_episodes": 0.0}

    def __post_init__(self):
        from policy.student.inputs import student_cloud

        student_cloud(self.points)
        for name in ("steps", "beta_decay_steps", "buffer_size", "batch_size", "update_every", "learning_starts",
                     "eval_every", "eval_episodes", "threads"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}: expected a positive integer, got {value!r}")
        if self.beta not in ("decay", "tars"):
            raise ValueError(f"beta: expected 'decay' or 'tars', got {self.beta!r}")
        if not 0 <= self.seed < 5:
            raise ValueError(f"seed: expected an integer in [0, 5) (each picks a block of collection seeds), "
                             f"got {self.seed!r}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate: expected > 0, got {self.learning_rate!r}")
        if isinstance(self.auxiliary_weight, bool) or not isinstance(self.auxiliary_weight, (int, float)) \
                or not (np.isfinite(self.auxiliary_weight) and self.auxiliary_weight >= 0):
            raise ValueError(f"auxiliary_weight: expected a finite weight >= 0, got {self.auxiliary_weight!r}")
        if self.auxiliary_input is not False and (self.auxiliary_input is not True or not self.auxiliary_weight):
            raise ValueError(f"auxiliary_input: expected a bool, True only with auxiliary_weight > 0, got "
                             f"{self.auxiliary_input!r} with auxiliary_weight {self.auxiliary_weight!r}")
        for name in ("downsample_share", "downsample_episodes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
                raise ValueError(f"{name}: expected a share in [0, 1], got {value!r}")
        if isinstance(self.ema_decay, bool) or not isinstance(self.ema_decay, (int, float)) \
                or not 0 <= self.ema_decay < 1:
            raise ValueError(f"ema_decay: expected a decay in [0, 1), got {self.ema_decay!r}")
        if self.learning_starts > self.buffer_size:
            raise ValueError(f"learning_starts: expected at most buffer_size={self.buffer_size}, got "
                             f"{self.learning_starts}")
        self.network_config()  # validates hidden, components and scale_floor

    def network_config(self):
        from policy.networks.vtp import VTPConfig
        from policy.student.inputs import AUXILIARY_DIM, PROPRIO_DIM

        return VTPConfig(proprio_dim=PROPRIO_DIM, hidden=tuple(self.hidden), components=self.components,
                         scale_floor=self.scale_floor, auxiliary_outputs=AUXILIARY_DIM if self.auxiliary_weight else 0,
                         auxiliary_input=self.auxiliary_input)

    def definition(self) -> dict:
        """The settings as a table cell's hash covers them (`ADDED_FIELDS` at their neutral value
        left out)."""
        return {k: v for k, v in asdict(self).items() if not (k in self.ADDED_FIELDS and v == self.ADDED_FIELDS[k])}

    @classmethod
    def from_dict(cls, data: dict) -> "StudentConfig":
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


def beta_at(config: StudentConfig, steps: int, updates: int) -> float:
    """The probability that the teacher's action is executed, after ``steps`` environment steps
    and ``updates`` gradient steps."""
    if config.beta == "tars":
        return (6 + updates % 5) / 10
    return max(0.0, 1.0 - steps / config.beta_decay_steps)


class StudentBuffer:
    """Ring buffer of student inputs and teacher labels (``capacity`` samples of a cloud of
    ``points`` rows), and ``auxiliary_dim`` auxiliary targets per sample when above 0; points
    and features are kept as float16."""

    def __init__(self, capacity: int, points: int, proprio_dim: int, action_dim: int, auxiliary_dim: int = 0):
        self.arrays = {"points": np.zeros((capacity, points, 3), np.float16),
                       "features": np.zeros((capacity, points, 3), np.float16),
                       "mask": np.zeros((capacity, points), bool),
                       "proprio": np.zeros((capacity, proprio_dim), np.float32),
                       "actions": np.zeros((capacity, action_dim), np.float32)}
        if auxiliary_dim:
            self.arrays["auxiliary"] = np.zeros((capacity, auxiliary_dim), np.float32)
        self.capacity, self.size, self.next = capacity, 0, 0

    def add(self, inputs: dict, action: np.ndarray, auxiliary: np.ndarray | None = None) -> None:
        for key, value in inputs.items():
            self.arrays[key][self.next] = value
        self.arrays["actions"][self.next] = action
        if "auxiliary" in self.arrays:
            self.arrays["auxiliary"][self.next] = auxiliary
        self.next = (self.next + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, rng: np.random.Generator, count: int) -> dict:
        """A uniform batch as float32 / bool torch tensors."""
        import torch

        rows = rng.integers(0, self.size, size=count)
        return {key: torch.as_tensor(value[rows].astype(np.float32) if value.dtype == np.float16 else value[rows])
                for key, value in self.arrays.items()}

    def save(self, path: Path) -> None:
        with atomic_path(path) as temporary:
            np.savez(temporary, size=self.size, next=self.next, **self.arrays)

    def load(self, path: Path) -> None:
        """Restore the buffer saved at ``path``; ValueError when it was saved with another
        capacity (e.g. an aggregated run has grown since)."""
        with np.load(path) as archive:
            if len(archive["actions"]) != self.capacity:
                raise ValueError(f"resume: the buffer in {str(path)!r} holds {len(archive['actions'])} slots, this "
                                 f"run {self.capacity} (buffer_size plus the aggregated runs' samples now)")
            for key in self.arrays:
                self.arrays[key][...] = archive[key]
            self.size, self.next = int(archive["size"]), int(archive["next"])

    def extend(self, path: Path) -> None:
        """Append the samples of the buffer saved at ``path`` (`save`; the same arrays and row
        shapes), oldest first."""
        with np.load(path) as archive:
            stored = int(archive["size"])
            start = (int(archive["next"]) - stored) % len(archive["actions"])  # the oldest sample
            rows = (start + np.arange(stored)) % len(archive["actions"])
            target = (self.next + np.arange(stored)) % self.capacity
            for key in self.arrays:
                self.arrays[key][target] = archive[key][rows]
        self.next = (self.next + stored) % self.capacity
        self.size = min(self.size + stored, self.capacity)


def evaluate_student(policy, task: str, episodes: int, points: int) -> dict:
    """``policy`` (a `StudentNetworkPolicy`) alone on the student-evaluation seeds."""
    from policy.rollout.episodes import make_env, run_episode
    from policy.student.inputs import student_cloud

    env = make_env(task, "full", cloud=student_cloud(points))
    runs = [run_episode(env, policy, seed_ranges.STUDENT_EVALUATION + k, task, "training") for k in range(episodes)]
    env.close()
    return {"success": float(np.mean([e.success for e in runs])),
            "return": float(np.mean([e.discounted_return() for e in runs])),
            "length": float(np.mean([e.length for e in runs]))}


def train_student(task: str, config: StudentConfig, out, teacher: str, vta: str | None = None,
                  resume: bool = False, command: str = "", progress: bool = True, init: str | None = None,
                  aggregate: tuple = ()) -> dict:
    """Distil ``teacher`` (a teacher path, or ``"scripted"``) into a student for ``task`` in
    ``out`` with DAgger, with the affordance network in folder ``vta`` (None: without), the
    network starting from the student in folder ``init`` (None: from scratch), the buffer
    starting with the samples of the runs in folders ``aggregate``; returns the run state.

    Raises:
        ValueError: ``out`` holds a run and ``resume`` is False; ``resume`` finds no checkpoint
            or one of another task, teacher, VTA, initial student, aggregated runs or settings
            (``steps`` may grow); ``init`` is not a student this run's network can start from;
            an ``aggregate`` folder holds no checkpointed buffer of this task, teacher, VTA and
            cloud.
    """
    import torch

    from policy.networks.vtp import VTPNetwork
    from policy.policies import load_policy
    from policy.rollout.episodes import make_env
    from policy.student.affordance import AffordanceModel
    from policy.student.inputs import DS_FACTOR, auxiliary_targets, student_cloud, thinned_observation
    from policy.student.student import StudentNetworkPolicy
    from tactile.progress import progress_bar

    out = Path(out)
    checkpoint = out / "checkpoint"
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    network_config = config.network_config()
    network = VTPNetwork(network_config)
    optimiser = torch.optim.Adam(network.parameters(), lr=config.learning_rate)
    affordance = AffordanceModel.load(vta) if vta else None
    student = StudentNetworkPolicy(network, affordance, deterministic=not config.sample, seed=config.seed,
                                   modality_flags=config.modality_flags, touch=config.touch)
    kept = copy.deepcopy(network) if config.ema_decay else network  # the network evaluated and saved
    aggregated = _aggregated_sizes(aggregate, task, teacher, vta, config)
    buffer = StudentBuffer(config.buffer_size + sum(aggregated), student_cloud(config.points).num_points,
                           network_config.proprio_dim, network_config.action_dim, network_config.auxiliary_outputs)
    rng = np.random.default_rng(config.seed)
    identity = {"task": task, "teacher": teacher, "vta": vta}
    if resume:
        state = _load_checkpoint(checkpoint, identity, config, network, optimiser, rng, buffer, student, kept,
                                 aggregate)
        if not same_source(state.get("init"), init):
            raise ValueError(f"resume: the checkpoint in {str(checkpoint)!r} started from {state.get('init')!r}, "
                             f"not from init {init!r}")
        state["resumed_with"].append(command)
    else:
        if (checkpoint / "state.pt").exists() or (out / "student.pt").exists():
            raise ValueError(f"out: {str(out)!r} already holds a student run; pass --resume or choose another folder")
        if init is not None:
            _start_from(init, network, config, vta)
            kept.load_state_dict(network.state_dict())
        for run in aggregate:
            buffer.extend(Path(run) / "checkpoint" / "buffer.npz")
        state = {**identity, "init": init, "aggregate": list(aggregate), "steps": 0, "episodes": 0, "updates": 0,
                 "wall_s": 0.0, "log": [], "best": None, "command": command, "normalised": init is not None}
    env = make_env(task, "full", cloud=student_cloud(config.points))
    expert = load_policy(teacher, env.unwrapped)
    bar = progress_bar(total=config.steps, initial=state["steps"], desc=f"{task} student (DAgger)", unit="step",
                       disable=not progress)
    losses, outcomes = [], []
    observation, episode_over, sparse = None, True, False
    chunk_start = time.perf_counter()
    while state["steps"] < config.steps:
        if episode_over:
            if hasattr(expert, "reset"):
                expert.reset()
            seed = seed_ranges.STUDENT_COLLECTION + SEED_STRIDE * config.seed + state["episodes"]
            observation, _ = env.reset(seed=seed)
            state["episodes"] += 1
            # the coin is only thrown when asked for, so that runs without it draw as they did
            sparse = bool(config.downsample_episodes) and rng.random() < config.downsample_episodes
        inputs = student.inputs(thinned_observation(observation, DS_FACTOR, rng) if sparse else observation)
        label = np.asarray(expert(observation), dtype=np.float64)
        buffer.add(inputs, label, auxiliary_targets(observation) if config.auxiliary_weight else None)
        beta = beta_at(config, state["steps"], state["updates"])
        action = label if rng.random() < beta else student.act(inputs)
        observation, _, terminated, truncated, info = env.step(action)
        episode_over = terminated or truncated
        if episode_over:
            outcomes.append(bool(info["is_success"]))
        state["steps"] += 1
        if buffer.size >= config.learning_starts and state["steps"] % config.update_every == 0:
            if not state["normalised"]:
                network.set_normalisation(torch.as_tensor(buffer.arrays["proprio"][:buffer.size]))
                state["normalised"] = True
            batch = buffer.sample(rng, config.batch_size)
            if config.downsample_share:
                batch = _downsampled(batch, rng, config.downsample_share)
            losses.append(_update(network, optimiser, batch, config.auxiliary_weight))
            if config.ema_decay:  # a shorter memory over the first updates (the random start fades)
                _follow(kept, network, min(config.ema_decay, state["updates"] / (state["updates"] + 9)))
            state["updates"] += 1
        bar.update(1)
        if state["steps"] % config.eval_every == 0 or state["steps"] == config.steps:
            evaluated = student if kept is network else StudentNetworkPolicy(
                kept, affordance, deterministic=not config.sample, seed=config.seed,
                modality_flags=config.modality_flags, touch=config.touch)
            evaluation = evaluate_student(evaluated, task, config.eval_episodes, config.points)
            state["wall_s"] += time.perf_counter() - chunk_start
            chunk_start = time.perf_counter()
            row = {"steps": state["steps"], "episodes": state["episodes"], "updates": state["updates"],
                   "wall_s": round(state["wall_s"], 1), "beta": round(beta, 3),
                   "loss": round(float(np.mean(losses)), 4) if losses else float("nan"),
                   "train_success": round(float(np.mean(outcomes)), 3) if outcomes else 0.0,
                   "eval_success": evaluation["success"], "eval_return": round(evaluation["return"], 3),
                   "eval_length": evaluation["length"]}
            losses, outcomes = [], []
            state["log"].append(row)
            best = state["best"]
            if best is None or (row["eval_success"], row["eval_return"]) > (best["eval_success"], best["eval_return"]):
                state["best"] = row
                _save_student(out, kept, config, state, affordance, vta)
            _save_checkpoint(checkpoint, config, network, optimiser, rng, buffer, student, state, kept)
            _write_log(out, state["log"], task)
            bar.set_postfix(beta=f"{beta:.2f}", loss=f"{row['loss']:.2f}", eval=f"{row['eval_success']:.2f}")
    bar.close()
    env.close()
    return state


def _start_from(init: str, network, config: StudentConfig, vta: str | None) -> None:
    """Load the weights (and proprioception normalisation) of the student in folder ``init``
    into ``network``; ValueError when that student's network, cloud, ablations or affordance
    network are not this run's."""
    import json

    import torch

    from policy.student.student import read_student_config, vta_weights

    try:
        info = read_student_config(init)
    except ValueError as error:
        raise ValueError(f"init: expected a student folder, got {str(init)!r} ({error})") from error
    settings = info.get("config", {})
    ours = {"network": config.network_config().to_dict(), "points": config.points,
            "modality_flags": config.modality_flags, "touch": config.touch}
    theirs = {"network": info.get("network"), "points": info.get("points"),
              "modality_flags": settings.get("modality_flags", True), "touch": settings.get("touch", True)}
    differ = [key for key in ours if json.loads(json.dumps(ours[key])) != theirs[key]]
    if differ:
        raise ValueError(f"init: the student in {str(init)!r} differs from this run in {differ}: "
                         f"{ {key: theirs[key] for key in differ} } against { {key: ours[key] for key in differ} }")
    their_vta = vta_weights(init, info)
    if their_vta != ((Path(vta) / "vta.pt").read_bytes() if vta else None):
        raise ValueError(f"init: the student in {str(init)!r} reads {'no' if their_vta is None else 'another'} "
                         f"affordance network than vta {vta!r}")
    try:
        network.load_state_dict(torch.load(Path(init) / "student.pt", map_location="cpu", weights_only=True))
    except (OSError, RuntimeError) as error:
        raise ValueError(f"init: {str(Path(init) / 'student.pt')!r} does not hold this network's weights "
                         f"({error})") from error


def _aggregated_sizes(runs, task: str, teacher: str, vta: str | None, config: StudentConfig) -> list:
    """The samples in each of the DAgger runs in folders ``runs``, checked to be of ``task``,
    labelled by ``teacher`` (the same folder or the same weights) through ``vta`` (the same
    weights) on this run's cloud, ablations and auxiliary targets; ValueError naming the first
    that is not."""
    from policy.student.student import read_student_config, vta_weights

    our_vta = (Path(vta) / "vta.pt").read_bytes() if vta else None
    sizes = []
    for run in runs:
        archive = Path(run) / "checkpoint" / "buffer.npz"
        try:
            info = read_student_config(run)
            with np.load(archive) as stored:
                sizes.append(int(stored["size"]))
                holds_auxiliary = "auxiliary" in stored.files
        except (OSError, ValueError, KeyError) as error:
            raise ValueError(f"aggregate: expected a DAgger run folder with checkpoint/buffer.npz, got "
                             f"{str(run)!r} ({error})") from error
        differ = []
        if info.get("task") != task:
            differ.append(f"task {info.get('task')!r}")
        if not same_teacher(info.get("teacher"), teacher):
            differ.append(f"teacher {info.get('teacher')!r}")
        if vta_weights(run, info) != our_vta:
            differ.append(f"VTA {info.get('vta_source')!r}")
        if info.get("points") != config.points:
            differ.append(f"points {info.get('points')!r}")
        settings = info.get("config", {})
        if (settings.get("modality_flags", True), settings.get("touch", True)) != (config.modality_flags, config.touch):
            differ.append("modality flags or touch")
        if config.auxiliary_weight and not holds_auxiliary:
            differ.append("auxiliary targets (none stored)")
        if differ:
            raise ValueError(f"aggregate: the run in {str(run)!r} differs from this one in {', '.join(differ)}")
    return sizes


def _follow(average, network, decay: float) -> None:
    """Move ``average``'s weights ``1 - decay`` of the way to ``network``'s; copy its buffers
    (the proprioception normalisation)."""
    import torch

    with torch.no_grad():
        for mean, weight in zip(average.parameters(), network.parameters()):
            mean.lerp_(weight, 1.0 - decay)
        for mean, value in zip(average.buffers(), network.buffers()):
            mean.copy_(value)


def _downsampled(batch: dict, rng: np.random.Generator, share: float) -> dict:
    """``batch`` with a random ``share`` of its samples' clouds thinned to the DS test's 4x fewer
    rows (`policy.student.inputs.downsampled_mask`); emptied rows read as empty slots do."""
    import torch

    from policy.student.inputs import DS_FACTOR, downsampled_mask

    mask = batch["mask"].numpy()
    chosen = rng.random(len(mask)) < share
    mask = torch.as_tensor(np.where(chosen[:, None], downsampled_mask(mask, DS_FACTOR, rng), mask))
    return {**batch, "mask": mask, "points": batch["points"] * mask[..., None],
            "features": batch["features"] * mask[..., None]}


def _update(network, optimiser, batch: dict, auxiliary_weight: float = 0.0) -> float:
    """One Adam step on the mixture's negative log-likelihood of the teacher's actions, plus
    ``auxiliary_weight`` times the auxiliary head's mean squared error when above 0; returns the
    negative log-likelihood."""
    import torch

    network.train()
    code = network.encoder(batch["points"], batch["features"], batch["mask"])
    nll = -network.mixture(code, batch["proprio"]).log_prob(batch["actions"]).mean()
    loss = nll
    if auxiliary_weight:
        loss = nll + auxiliary_weight * (network.auxiliary(code) - batch["auxiliary"]).square().mean()
    optimiser.zero_grad()
    loss.backward()
    torch.nn.utils.clip_grad_norm_(network.parameters(), 1.0)
    optimiser.step()
    return nll.item()


def _save_student(out: Path, network, config: StudentConfig, state: dict, affordance, vta) -> None:
    """The student folder's files for the current network (see the module docstring)."""
    write_torch_atomic(out / "student.pt", network.state_dict())
    if affordance is not None:
        copy_vta(vta, out)
    write_json_atomic(out / "config.json", {
        "format_version": 1, "kind": "vtp_student", "task": state["task"], "teacher": portable_path(state["teacher"]),
        "vta": "vta" if affordance is not None else None, "vta_source": state["vta"],
        "init": portable_path(state["init"]) if state.get("init") else None,
        "aggregate": [portable_path(run) for run in state.get("aggregate", [])], "points": config.points,
        "network": config.network_config().to_dict(), "config": asdict(config), "command": state["command"],
        "resumed_with": state.get("resumed_with", []), "best": state["best"],
        "observation": "full mode: cloud, cloud_features, cloud_mask, proprio, tactile_wrench (policy.student.inputs)"})
    write_reference(out, state["task"], config, network, affordance)


def copy_vta(vta, out: Path) -> None:
    """Copy the VTA folder ``vta``'s ``vta.pt`` and ``config.json`` into the student folder
    ``out``'s ``vta/``, unless it holds them already."""
    if (out / "vta" / "vta.pt").exists():
        return
    (out / "vta").mkdir(parents=True, exist_ok=True)
    for name in ("vta.pt", "config.json"):
        with atomic_path(out / "vta" / name) as temporary:
            shutil.copyfile(Path(vta) / name, temporary)


def write_reference(out: Path, task: str, config: StudentConfig, network, affordance) -> None:
    """Evaluation seed 0's first observation's network inputs and the student's deterministic
    action on them (a test reloads the folder and checks it)."""
    from policy.rollout.episodes import make_env
    from policy.student.inputs import student_cloud
    from policy.student.student import StudentNetworkPolicy

    observation, _ = make_env(task, "full", cloud=student_cloud(config.points)).reset(seed=0)
    policy = StudentNetworkPolicy(network, affordance, deterministic=True, modality_flags=config.modality_flags,
                                  touch=config.touch)
    inputs = policy.inputs(observation)
    write_json_atomic(out / "reference.json", {
        "task": task, "seed": 0, "inputs": {key: np.asarray(value, dtype=float).tolist() for key, value in inputs.items()},
        "action": policy.act(inputs).tolist()})


def _save_checkpoint(checkpoint: Path, config, network, optimiser, rng, buffer, student, state, kept) -> None:
    """Buffer first, then state.pt: a checkpoint without state.pt is partial."""
    buffer.save(checkpoint / "buffer.npz")
    write_torch_atomic(checkpoint / "state.pt", {
        "config": asdict(config), "network": network.state_dict(), "optimiser": optimiser.state_dict(),
        "rng": rng.bit_generator.state, "sampling": student.generator.get_state(), "state": state,
        **({"average": kept.state_dict()} if kept is not network else {})})


def _load_checkpoint(checkpoint: Path, identity: dict, config, network, optimiser, rng, buffer, student, kept,
                     aggregate: tuple) -> dict:
    import torch

    try:
        stored = torch.load(checkpoint / "state.pt", map_location="cpu", weights_only=False)
    except (OSError, RuntimeError) as error:
        raise ValueError(f"resume: no readable student checkpoint in {str(checkpoint)!r} ({error})") from error
    state = stored["state"]
    same = state["task"] == identity["task"] and all(same_source(state[k], identity[k]) for k in ("teacher", "vta"))
    if not same:
        raise ValueError(f"resume: the checkpoint in {str(checkpoint)!r} is of {[state[k] for k in identity]}, "
                         f"not {list(identity.values())} (task, teacher, vta)")
    aggregated = state.get("aggregate", [])
    if len(aggregated) != len(aggregate) or not all(map(same_source, aggregated, aggregate)):
        raise ValueError(f"resume: the checkpoint in {str(checkpoint)!r} aggregated {aggregated}, not "
                         f"{list(aggregate)}")
    check_only_steps_changed(asdict(StudentConfig.from_dict(stored["config"])), asdict(config))
    network.load_state_dict(stored["network"])
    if kept is not network:
        kept.load_state_dict(stored["average"])
    optimiser.load_state_dict(stored["optimiser"])
    rng.bit_generator.state = stored["rng"]
    student.generator.set_state(stored["sampling"])
    buffer.load(checkpoint / "buffer.npz")
    state.setdefault("resumed_with", [])
    return state


def _write_log(out: Path, log: list, task: str) -> None:
    from policy.learn.teacher import plot_learning_curve

    write_csv_atomic(out / "training.csv", LOG_COLUMNS, log)
    plot_learning_curve(out / "learning_curve.png", {"student": log}, f"{task} student (DAgger steps)")

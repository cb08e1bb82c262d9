"""Teaching a trained student's encoder to read the DS test's sparse cloud as it reads the full
one (resumable): a fine-tuning stage after DAgger.

Reads top to bottom. The DS test runs the same weights on 4x fewer points. If the sparse
cloud's code equals the full cloud's, every output after the code does too. So only the
encoder trains; the auxiliary head, the MLP and the mixture stay the starting student's, and no
teacher labels anything.

1. **Collect.** The starting student (``init``) runs ``samples`` steps of its task on the
   collection seeds ``policy.seeds.STUDENT_COLLECTION + episode_offset + k``. Every step's
   network inputs are kept twice: on the full cloud and on the DS test's sparser one
   (`policy.student.inputs.thinned_observation`, the student's VTA run on each). The student acts
   on the full cloud in odd episodes and on the sparse one in even ones, so the states a DS
   student reaches are among the samples.
2. **Targets.** A reference student's encoder (``target``, frozen; by default ``init``) codes
   every full input.
3. **Train.** Adam on the encoder alone: the mean squared distance of its codes of the sparse and
   of the full inputs to the targets, each over the targets' mean variance, summed. With
   ``metric="trunk"`` the distance is taken after the map the frozen network applies to a code
   first: the trunk's first linear layer restricted to the code, plus its auxiliary-estimate
   columns through the auxiliary head, ``M = W_code + W_aux A`` (latent -> hidden). Its output
   differs between two codes by ``M (c1 - c2)`` whatever the proprioception, so the code's error
   is weighed by how much the MLP reads each direction of it.

A run resumes from its checkpoint (the samples, in chunks written at episode ends, the encoder,
the optimiser, the generator and the counters): an interrupted run and an uninterrupted one end
with the same weights.

Output folder, a student folder as `policy.learn.dagger` writes one (`StudentPolicy` loads it)::

    student.pt, config.json, vta/   the student after the last update (config.json: the starting
                                    student's, its training kept under ``earlier_stages``, this
                                    run's command and settings under ``command`` and ``consistency``)
    reference.json                  a stored observation's network inputs and the student's action on them
    training.csv                    code errors and loss against updates
    learning_curve.png              the sparse and the full cloud's code error against updates
    checkpoint/                     state.pt, samples-*.npz: what --resume needs (not shipped)
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from policy import seeds as seed_ranges
from policy.learn.resume import check_only_steps_changed
from tactile.files import atomic_path, portable_path, write_csv_atomic, write_json_atomic, write_torch_atomic

LOG_COLUMNS = ("updates", "wall_s", "loss", "sparse_code_error", "full_code_error")
CLOUD_KEYS = ("points", "features", "mask")
ERROR_ROWS = 512  # samples (the first collected) on which the code errors are logged
TARGET_BATCH = 256  # samples per frozen-encoder pass when coding the targets
EPISODE_BLOCK = seed_ranges.AFFORDANCE_EPISODES - seed_ranges.STUDENT_COLLECTION
METRICS = ("code", "trunk")  # where a consistency run measures the codes' distance (`ConsistencyConfig.metric`)


@dataclass(frozen=True)
class ConsistencyConfig:
    """Settings of a consistency run (saved with it).

    Attributes:
        samples: environment steps collected (each kept on both clouds).
        updates: Adam steps on the encoder.
        batch_size: samples per step (each seen on both clouds).
        learning_rate: Adam learning rate.
        episode_offset: first collection episode within ``policy.seeds.STUDENT_COLLECTION``'s block
            (DAgger runs use ``1,000,000 * seed + k`` of it: choose an offset no run reaches).
        seed: seeds the thinning and the batches.
        threads: torch CPU threads.
        checkpoint_every: collection steps between checkpoints (at the next episode's end), and
            updates between log rows and checkpoints.
        metric: where the codes' distance is measured: "code" (the code itself) or "trunk" (the
            frozen trunk's first linear layer's view of it, ``M = W_code + W_aux A``; module
            docstring, 3).
    """

    samples: int = 15_000
    updates: int = 4_000
    batch_size: int = 32
    learning_rate: float = 1e-4
    episode_offset: int = 3_500_000
    seed: int = 7
    threads: int = 1
    checkpoint_every: int = 500
    metric: str = "code"

    def __post_init__(self):
        if self.metric not in METRICS:
            raise ValueError(f"metric: expected one of {METRICS}, got {self.metric!r}")
        for name in ("samples", "updates", "batch_size", "threads", "checkpoint_every"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}: expected a positive integer, got {value!r}")
        if not 0 <= self.episode_offset <= EPISODE_BLOCK - self.samples:
            raise ValueError(f"episode_offset: expected 0 .. {EPISODE_BLOCK - self.samples} (the student "
                             f"collection block holds {EPISODE_BLOCK} episodes), got {self.episode_offset!r}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate: expected a positive rate, got {self.learning_rate!r}")


def train_consistency(init, out, config: ConsistencyConfig = ConsistencyConfig(), target=None,
                      resume: bool = False, command: str = "", progress: bool = True) -> dict:
    """Fine-tune the encoder of the student in folder ``init`` (see the module docstring) into
    the student folder ``out``; ``target``: the student folder whose full-cloud codes are the
    targets (None: ``init``). Returns the run state (``updates``, ``wall_s``, ``log``).

    Raises:
        ValueError: ``init`` or ``target`` is not a student folder; ``target``'s network, cloud,
            ablations or VTA are not ``init``'s; ``out`` holds a run and ``resume`` is False;
            ``resume`` finds no checkpoint, or one of another init, target or settings
            (``updates`` may grow).
    """
    import torch

    from policy.student.student import check_same_inputs, load_student, student_digest

    out, init = Path(out), Path(init)
    target = init if target is None else Path(target)
    checkpoint = out / "checkpoint"
    torch.set_num_threads(config.threads)
    student = load_student(init, "init")
    reference = load_student(target, "target")
    check_same_inputs(student, reference, init, target, "target", "init")
    identity = {"init": portable_path(init), "init_weights": student_digest(init),
                "target": portable_path(target), "target_weights": student_digest(target)}
    encoder = student.network.encoder
    optimiser = torch.optim.Adam(encoder.parameters(), lr=config.learning_rate)
    rng = np.random.default_rng(config.seed)
    samples = _empty_samples(config.samples, student)
    if resume:
        state = _load_checkpoint(checkpoint, identity, config, samples, student, optimiser, rng)
        state["resumed_with"].append(command)
    else:
        if (checkpoint / "state.pt").exists() or (out / "student.pt").exists():
            raise ValueError(f"out: {str(out)!r} already holds a student run; pass --resume or choose another folder")
        state = {**identity, "steps": 0, "episodes": 0, "chunks": 0, "updates": 0, "wall_s": 0.0, "log": [],
                 "target_sparse_error": None, "command": command, "resumed_with": []}
    task = student.info["task"]
    if state["steps"] < config.samples:  # counts its own time into state["wall_s"]
        _collect(student, task, config, samples, rng, state, checkpoint, optimiser, progress)
    started = time.perf_counter()
    view = code_view(student.network, config.metric)
    targets = view(_codes(reference.network.encoder, samples["full"]))
    scale = targets.var(0).mean()

    def errors() -> dict:
        return {f"{name}_code_error": _code_error(encoder, view, samples[name], targets, scale)
                for name in ("sparse", "full")}

    if state["target_sparse_error"] is None:
        state["target_sparse_error"] = _code_error(reference.network.encoder, view, samples["sparse"], targets, scale)
    if not state["log"]:
        state["log"].append({"updates": 0, "wall_s": round(state["wall_s"], 1), "loss": None, **errors()})
    for parameter in student.network.parameters():
        parameter.requires_grad_(False)
    for parameter in encoder.parameters():
        parameter.requires_grad_(True)
    from tactile.progress import progress_bar

    bar = progress_bar(total=config.updates, initial=state["updates"], desc=f"{task} encoder (consistency)",
                       unit="update", disable=not progress)
    losses = []
    encoder.train()
    while state["updates"] < config.updates:
        rows = torch.as_tensor(rng.integers(0, config.samples, size=config.batch_size))
        loss = sum((view(encoder(*_rows(samples[name], rows))) - targets[rows]).square().mean() / scale
                   for name in ("full", "sparse"))
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses.append(loss.item())
        state["updates"] += 1
        bar.update(1)
        if state["updates"] % config.checkpoint_every == 0 or state["updates"] == config.updates:
            state["wall_s"] += time.perf_counter() - started
            started = time.perf_counter()
            row = {"updates": state["updates"], "wall_s": round(state["wall_s"], 1),
                   "loss": round(float(np.mean(losses)), 5), **errors()}
            losses = []
            state["log"].append(row)
            bar.set_postfix(sparse=f"{row['sparse_code_error']:.4f}")
            _save_checkpoint(checkpoint, config, student, optimiser, rng, state)
    bar.close()
    encoder.eval()
    _save_student(out, init, student, config, state)
    return state


def _empty_samples(count: int, student) -> dict:
    """Both clouds' arrays for ``count`` samples of ``student``'s cloud, zeroed."""
    from policy.student.inputs import student_cloud

    rows = student_cloud(int(student.info["points"])).num_points
    return {name: {"points": np.zeros((count, rows, 3), np.float32), "features": np.zeros((count, rows, 3), np.float32),
                   "mask": np.zeros((count, rows), bool)} for name in ("full", "sparse")}


def _rows(cloud: dict, rows):
    """The encoder's three inputs (torch) for ``rows`` of one cloud's arrays."""
    import torch

    return tuple(torch.as_tensor(cloud[key][rows]) for key in CLOUD_KEYS)


def _codes(encoder, cloud: dict):
    """(samples, latent) codes of every sample of ``cloud``, without gradients."""
    import torch

    count = len(cloud["mask"])
    with torch.no_grad():
        return torch.cat([encoder(*_rows(cloud, slice(k, k + TARGET_BATCH))) for k in range(0, count, TARGET_BATCH)])


def code_view(network, metric: str):
    """The map a consistency run measures codes (B, latent) through (`ConsistencyConfig.metric`):
    the identity for "code"; for "trunk", ``c -> c M^T`` with ``M = W_code + W_aux A`` (hidden,
    latent) from ``network``'s frozen weights (a `policy.networks.vtp.VTPNetwork`), the part of
    its trunk's first linear layer that a code moves."""
    import torch

    if metric == "code":
        return lambda codes: codes
    first = network.trunk[0]
    latent = network.config.latent
    with torch.no_grad():
        weight = first.weight[:, :latent].clone()
        if network.config.auxiliary_input:
            estimate = first.weight[:, -network.config.auxiliary_outputs:]
            weight += estimate @ network.auxiliary_head.weight
    return lambda codes: codes @ weight.T


def _code_error(encoder, view, cloud: dict, targets, scale) -> float:
    """The mean squared distance of ``encoder``'s codes of ``cloud``'s first ``ERROR_ROWS``
    samples, seen through ``view``, to their ``targets``, over ``scale`` (the targets' mean
    variance), to 5 decimals."""
    import torch

    with torch.no_grad():
        codes = view(encoder(*_rows(cloud, slice(0, ERROR_ROWS))))
    return round(float((codes - targets[:ERROR_ROWS]).square().mean() / scale), 5)


def _collect(student, task: str, config: ConsistencyConfig, samples: dict, rng, state: dict, checkpoint: Path,
             optimiser, progress: bool) -> None:
    """Fill ``samples`` from ``state["steps"]`` on (see the module docstring, 1), checkpointing
    at the first episode end ``checkpoint_every`` steps after the last checkpoint, and at the end."""
    from policy.rollout.episodes import make_env
    from policy.student.inputs import DS_FACTOR, student_cloud, thinned_observation
    from tactile.progress import progress_bar

    env = make_env(task, "full", cloud=student_cloud(int(student.info["points"])))
    bar = progress_bar(total=config.samples, initial=state["steps"], desc=f"{task} consistency samples",
                       unit="step", disable=not progress)
    started, saved, over, on_sparse, observation = time.perf_counter(), state["steps"], True, False, None
    while state["steps"] < config.samples:
        if over:
            if state["steps"] - saved >= config.checkpoint_every:
                state["wall_s"] += time.perf_counter() - started
                started = time.perf_counter()
                _save_chunk(checkpoint, samples, saved, state)
                _save_checkpoint(checkpoint, config, student, optimiser, rng, state)
                saved = state["steps"]
            observation, _ = env.reset(seed=seed_ranges.STUDENT_COLLECTION + config.episode_offset + state["episodes"])
            state["episodes"] += 1
            on_sparse = state["episodes"] % 2 == 0
        step = state["steps"]
        inputs = {"full": student.inputs(observation),
                  "sparse": student.inputs(thinned_observation(observation, DS_FACTOR, rng))}
        for name, values in inputs.items():
            for key in CLOUD_KEYS:
                samples[name][key][step] = values[key]
        observation, _, terminated, truncated, _ = env.step(student.act(inputs["sparse" if on_sparse else "full"]))
        over = terminated or truncated
        state["steps"] += 1
        bar.update(1)
    bar.close()
    env.close()
    state["wall_s"] += time.perf_counter() - started
    _save_chunk(checkpoint, samples, saved, state)
    _save_checkpoint(checkpoint, config, student, optimiser, rng, state)


def _save_chunk(checkpoint: Path, samples: dict, start: int, state: dict) -> None:
    """Samples ``start .. state["steps"]`` as ``samples-NNN.npz``."""
    checkpoint.mkdir(parents=True, exist_ok=True)
    arrays = {f"{name}_{key}": samples[name][key][start:state["steps"]] for name in samples for key in CLOUD_KEYS}
    with atomic_path(checkpoint / f"samples-{state['chunks']:03d}.npz") as temporary:
        with open(temporary, "wb") as file:
            np.savez(file, start=start, **arrays)
    state["chunks"] += 1


def _save_checkpoint(checkpoint: Path, config, student, optimiser, rng, state: dict) -> None:
    """``state.pt``, written after the chunks it counts: without it a checkpoint is partial."""
    write_torch_atomic(checkpoint / "state.pt", {
        "config": asdict(config), "encoder": student.network.encoder.state_dict(),
        "optimiser": optimiser.state_dict(), "rng": rng.bit_generator.state, "state": state})


def _load_checkpoint(checkpoint: Path, identity: dict, config, samples: dict, student, optimiser, rng) -> dict:
    import torch

    try:
        stored = torch.load(checkpoint / "state.pt", map_location="cpu", weights_only=False)
    except (OSError, RuntimeError) as error:
        raise ValueError(f"resume: no readable consistency checkpoint in {str(checkpoint)!r} ({error})") from error
    state = stored["state"]
    differ = [key for key in ("init_weights", "target_weights") if state[key] != identity[key]]
    if differ:  # the weights decide, however their folders are spelt
        raise ValueError(f"resume: the checkpoint in {str(checkpoint)!r} started from init {state['init']!r} and "
                         f"target {state['target']!r}, whose {differ} are not those of {identity['init']!r} and "
                         f"{identity['target']!r}")
    check_only_steps_changed(stored["config"], asdict(config), steps="updates")
    for chunk in range(state["chunks"]):
        with np.load(checkpoint / f"samples-{chunk:03d}.npz") as arrays:
            start = int(arrays["start"])
            for name in samples:
                for key in CLOUD_KEYS:
                    values = arrays[f"{name}_{key}"]
                    samples[name][key][start:start + len(values)] = values
    student.network.encoder.load_state_dict(stored["encoder"])
    optimiser.load_state_dict(stored["optimiser"])
    rng.bit_generator.state = stored["rng"]
    return state


def _save_student(out: Path, init: Path, student, config: ConsistencyConfig, state: dict) -> None:
    """The student folder's files (see the module docstring)."""
    import json

    from policy.learn.dagger import StudentConfig, copy_vta, write_reference
    from policy.student.student import fold_stage

    info = json.loads((init / "config.json").read_text())
    earlier = fold_stage(info)
    info.update({"init": state["init"], "aggregate": [], "command": state["command"],
                 "resumed_with": state["resumed_with"], "best": None, "earlier_stages": earlier,
                 "consistency": {"config": asdict(config), "target": state["target"],
                                 "target_weights": state["target_weights"], "init_weights": state["init_weights"],
                                 "wall_s": round(state["wall_s"], 1),
                                 "target_sparse_code_error": state["target_sparse_error"],
                                 "first": state["log"][0], "last": state["log"][-1]}})
    write_torch_atomic(out / "student.pt", student.network.state_dict())
    if info.get("vta"):
        copy_vta(init / "vta", out)
    write_json_atomic(out / "config.json", info)
    write_reference(out, info["task"], StudentConfig.from_dict(info["config"]), student.network, student.vta)
    write_csv_atomic(out / "training.csv", LOG_COLUMNS, state["log"])
    plot_code_errors(out / "learning_curve.png", state["log"], f"{info['task']} encoder consistency")


def plot_code_errors(path: Path, log: list, title: str) -> Path:
    """The sparse and the full cloud's code error (over the code's variance) against updates."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    from tactile.files import save_figure_atomic

    figure, axes = plt.subplots(figsize=(6, 3.6))
    updates = [row["updates"] for row in log]
    for key, label in (("sparse_code_error", "4x sparser cloud"), ("full_code_error", "full cloud")):
        axes.plot(updates, [row[key] for row in log], "-o", markersize=3, label=label)
    axes.set_xlabel("encoder updates")
    axes.set_ylabel("code error / code variance")
    axes.set_ylim(bottom=0)
    axes.set_title(title)
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    try:
        return save_figure_atomic(figure, path, dpi=110, bbox_inches="tight")
    finally:
        plt.close(figure)

"""Training VTA, the affordance network, on a teacher's own rollouts (resumable).

Reads top to bottom: record the teacher's episodes in full observation mode with the student's
cloud (`record_frames`, on the VTA seed block), label them (`policy.student.labels`), split by
episode (the last ``held_out`` share is never trained on), train the PointNet++ with a
class-weighted binary cross-entropy over the real points, and measure per-point AUROC,
precision and recall at 0.5 on the held-out episodes.

Which frames: the contact label trains on frames with a tactile point (as the TARS code trains
only on environments in contact); the hindsight label on every frame of the successful episodes.
Both are also scored on a common yardstick, the hindsight label of the held-out camera points
(how well each says *before* touch where touch will be).

Output folder::

    vta.pt, config.json    the network and its label, config, command and held-out metrics
    reference.json         a stored cloud and the network's affordance on it (a test checks it)
    training.csv           loss and held-out AUROC against training steps
    affordance.png         a held-out cloud before contact: label beside prediction
    frames.npz             the recorded teacher frames (reused by --resume; not shipped)
    checkpoint.pt          network, optimiser, step, log, generator state (what --resume needs)
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from policy import seeds as seed_ranges
from policy.learn.resume import check_only_steps_changed, same_source
from tactile.files import atomic_path, portable_path, save_figure_atomic, write_csv_atomic, write_json_atomic, write_torch_atomic

LOG_COLUMNS = ("step", "wall_s", "loss", "held_out_auroc")


@dataclass(frozen=True)
class VTAConfig:
    """Settings of a VTA run (saved with it).

    Attributes:
        label: ``contact`` (TARS: tactile points in contact) or ``hindsight`` (camera points near
            where the teacher's pads will touch, and tactile points in contact).
        episodes: teacher episodes recorded (full observation mode).
        points: rows of the student cloud (`policy.student.inputs.student_cloud`).
        radius: m, hindsight label radius.
        steps: gradient steps.
        batch_size: frames per step.
        learning_rate: Adam learning rate.
        held_out: share of the episodes kept for measuring (the last ones).
        eval_every: steps between held-out measurements (and checkpoints).
        seed: seeds batch sampling and the network's initialisation.
        threads: torch CPU threads.
    """

    label: str = field(default="hindsight", metadata={"choices": ("contact", "hindsight")})
    episodes: int = 40
    points: int = 640
    radius: float = 0.01
    steps: int = 3000
    batch_size: int = 16
    learning_rate: float = 1e-3
    held_out: float = 0.2
    eval_every: int = 250
    seed: int = 0
    threads: int = 2

    def __post_init__(self):
        from policy.student.affordance import modality_features
        from policy.student.inputs import student_cloud

        modality_features(self.label)
        student_cloud(self.points)
        for name in ("episodes", "steps", "batch_size", "eval_every", "threads"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}: expected a positive integer, got {value!r}")
        if self.episodes < 2:
            raise ValueError(f"episodes: expected at least 2 (some are held out), got {self.episodes}")
        if not (0 < self.held_out < 1 and self.radius > 0 and self.learning_rate > 0):
            raise ValueError(f"held_out in (0, 1), radius > 0 m and learning_rate > 0 expected; got "
                             f"{self.held_out!r}, {self.radius!r}, {self.learning_rate!r}")


def record_frames(task: str, teacher: str, episodes: int, points: int, progress: bool = True) -> dict:
    """Every observation of ``episodes`` deterministic episodes of ``teacher`` (``"scripted"``
    or a teacher path) on the VTA seeds, in full mode with a student cloud of ``points`` rows.

    Returns arrays over all F frames: ``clouds`` (F, N, 3) float32 m world frame, ``one_hot``
    (F, N, 2) uint8 [visual, tactile], ``mask`` (F, N) bool, ``states`` (F, STATE_DIM),
    ``episode`` (F,) int, and per episode ``success`` (E,) bool and ``seeds`` (E,).
    """
    from policy.policies import load_policy
    from policy.rollout.episodes import make_env, run_episode
    from policy.student.inputs import student_cloud
    from tactile.progress import progress_bar

    env = make_env(task, "full", cloud=student_cloud(points))
    policy = load_policy(teacher, env.unwrapped)
    frames = {"clouds": [], "one_hot": [], "mask": [], "states": [], "episode": []}
    success, seeds = [], []
    for k in progress_bar(range(episodes), desc=f"{task} teacher frames", unit="episode", disable=not progress):
        def observe(observation, k=k):
            frames["clouds"].append(observation["cloud"].astype(np.float32))
            frames["one_hot"].append(observation["cloud_features"].astype(np.uint8))
            frames["mask"].append(observation["cloud_mask"].astype(bool))
            frames["states"].append(observation["state"])
            frames["episode"].append(k)

        seed = seed_ranges.AFFORDANCE_EPISODES + k
        success.append(run_episode(env, policy, seed, task, teacher, observe=observe).success)
        seeds.append(seed)
    env.close()
    arrays = {name: np.asarray(values) for name, values in frames.items()}
    arrays.update(success=np.array(success), seeds=np.array(seeds))
    return arrays


def label_frames(frames: dict, label: str, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(labels (F, N) float32, used (F,) bool): each frame's labels under ``label`` and whether
    it trains and scores that label (see the module docstring)."""
    from policy.student.labels import contact_labels, hindsight_labels

    contact = contact_labels(frames["one_hot"], frames["mask"])
    if label == "contact":
        return contact, contact.any(axis=1)
    labels, used = contact.copy(), np.zeros(len(contact), dtype=bool)
    for k in np.flatnonzero(frames["success"]):
        rows = frames["episode"] == k
        labels[rows] = hindsight_labels(frames["clouds"][rows], frames["one_hot"][rows], frames["mask"][rows],
                                        frames["states"][rows], radius, np.random.default_rng(k))
        used[rows] = True
    return labels, used


def auroc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve (the Mann-Whitney statistic, ties counted half); NaN without
    both classes."""
    from scipy.stats import rankdata

    labels = np.asarray(labels) > 0.5
    positives, negatives = labels.sum(), (~labels).sum()
    if positives == 0 or negatives == 0:
        return float("nan")
    ranks = rankdata(scores)
    return float((ranks[labels].sum() - positives * (positives + 1) / 2) / (positives * negatives))


def point_metrics(scores: np.ndarray, labels: np.ndarray) -> dict:
    """Per-point AUROC, precision and recall at 0.5 (NaN where undefined), and the counts."""
    labels = np.asarray(labels) > 0.5
    predicted = np.asarray(scores) >= 0.5
    hits = int((predicted & labels).sum())
    return {"auroc": auroc(scores, labels),
            "precision": hits / int(predicted.sum()) if predicted.any() else float("nan"),
            "recall": hits / int(labels.sum()) if labels.any() else float("nan"),
            "points": int(len(labels)), "positives": int(labels.sum())}


def _tensors(frames: dict, rows: np.ndarray):
    import torch

    from policy.envs.base import STATE
    from policy.student.inputs import tcp_relative_points

    mask = frames["mask"][rows]
    points = tcp_relative_points(frames["clouds"][rows], frames["states"][rows][:, STATE["tcp_pos"]], mask)
    return (torch.as_tensor(points), torch.as_tensor(frames["one_hot"][rows].astype(np.float32)),
            torch.as_tensor(mask))


def predict_frames(model, frames: dict, rows: np.ndarray, batch: int = 32) -> np.ndarray:
    """(len(rows), N) float32 affordance of the frames ``rows`` (0 on empty slots)."""
    import torch

    model.network.eval()
    out = []
    with torch.no_grad():
        for start in range(0, len(rows), batch):
            points, one_hot, mask = _tensors(frames, rows[start:start + batch])
            out.append((torch.sigmoid(model.logits(points, one_hot, mask)) * mask).numpy())
    model.network.train()
    return np.concatenate(out) if out else np.zeros((0, frames["mask"].shape[1]), np.float32)


def held_out_metrics(model, frames: dict, labels: np.ndarray, used: np.ndarray, test: np.ndarray,
                     radius: float) -> dict:
    """Metrics on the held-out frames: ``own`` (the model's label, all real points of the frames
    it uses) and ``camera_hindsight`` (the hindsight label of the camera points of successful
    held-out episodes, before contact included)."""
    from policy.student.labels import hindsight_labels

    rows = np.flatnonzero(test & used)
    scores = predict_frames(model, frames, rows)
    real = frames["mask"][rows]
    metrics = {"own": point_metrics(scores[real], labels[rows][real])}
    successful = np.flatnonzero(test & frames["success"][frames["episode"]])
    if len(successful):
        hindsight = np.concatenate([
            hindsight_labels(frames["clouds"][successful][frames["episode"][successful] == k],
                             frames["one_hot"][successful][frames["episode"][successful] == k],
                             frames["mask"][successful][frames["episode"][successful] == k],
                             frames["states"][successful][frames["episode"][successful] == k],
                             radius, np.random.default_rng(int(k)))
            for k in np.unique(frames["episode"][successful])])
        camera = (frames["one_hot"][successful][..., 0] > 0) & frames["mask"][successful]
        scores = predict_frames(model, frames, successful)
        metrics["camera_hindsight"] = point_metrics(scores[camera], hindsight[camera])
    return metrics


def train_vta(task: str, config: VTAConfig, out, teacher: str, resume: bool = False, command: str = "",
              progress: bool = True) -> dict:
    """Record, label and train a VTA for ``task`` into ``out``; returns the saved config payload.

    Raises:
        ValueError: ``out`` holds a run and ``resume`` is False, or ``resume`` finds no
            checkpoint or one of other settings; or no recorded episode gives a training frame.
    """
    import torch
    from torch.nn import functional

    from policy.student.affordance import AffordanceModel
    from tactile.progress import progress_bar

    out = Path(out)
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    model = AffordanceModel(config.label)
    optimiser = torch.optim.Adam(model.network.parameters(), lr=config.learning_rate)
    state = {"step": 0, "wall_s": 0.0, "log": [], "command": command}
    rng = np.random.default_rng(config.seed)
    if resume:
        state = _load_checkpoint(out, task, config, teacher, model, optimiser, rng)
        state["resumed_with"].append(command)
        frames = dict(np.load(out / "frames.npz"))
    else:
        if (out / "checkpoint.pt").exists() or (out / "vta.pt").exists():
            raise ValueError(f"out: {str(out)!r} already holds a VTA run; pass --resume or choose another folder")
        frames = record_frames(task, teacher, config.episodes, config.points, progress)
        with atomic_path(out / "frames.npz") as temporary:
            np.savez(temporary, **frames)
    labels, used = label_frames(frames, config.label, config.radius)
    episodes = len(frames["success"])
    test = frames["episode"] >= episodes - max(1, int(round(config.held_out * episodes)))
    train_rows = np.flatnonzero(used & ~test)
    if not len(train_rows):
        raise ValueError(f"episodes: none of the {episodes} recorded {task} episodes gives a training frame for "
                         f"the {config.label} label (no contact, or no success)")
    real = frames["mask"][train_rows]
    positives = labels[train_rows][real].mean()
    pos_weight = torch.tensor(float(np.clip((1 - positives) / max(positives, 1e-6), 1.0, 100.0)))
    bar = progress_bar(total=config.steps, initial=state["step"], desc=f"{task} VTA ({config.label})", unit="step",
                       disable=not progress)
    losses = []
    while state["step"] < config.steps:
        start = time.perf_counter()
        rows = rng.choice(train_rows, size=config.batch_size)
        points, one_hot, mask = _tensors(frames, rows)
        target = torch.as_tensor(labels[rows])
        loss = functional.binary_cross_entropy_with_logits(model.logits(points, one_hot, mask)[mask], target[mask],
                                                           pos_weight=pos_weight)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses.append(loss.item())
        state["step"] += 1
        state["wall_s"] += time.perf_counter() - start
        bar.update(1)
        if state["step"] % config.eval_every == 0 or state["step"] == config.steps:
            metrics = held_out_metrics(model, frames, labels, used, test, config.radius)
            state["log"].append({"step": state["step"], "wall_s": round(state["wall_s"], 1),
                                 "loss": round(float(np.mean(losses)), 5),
                                 "held_out_auroc": round(metrics["own"]["auroc"], 4)})
            losses = []
            state["metrics"] = metrics
            bar.set_postfix(loss=f"{state['log'][-1]['loss']:.3f}", auroc=f"{metrics['own']['auroc']:.3f}")
            _save_checkpoint(out, task, config, teacher, model, optimiser, rng, state)
            _write_log(out, state["log"])
    bar.close()
    info = {"task": task, "teacher": portable_path(teacher), "config": asdict(config), "command": state["command"],
            "resumed_with": state.get("resumed_with", []), "steps": state["step"],
            "wall_s": round(state["wall_s"], 1), "frames": {"train": int(len(train_rows)),
                                                            "held_out": int((test & used).sum())},
            "held_out_episodes": int(test[np.searchsorted(frames["episode"], np.arange(episodes))].sum()),
            "metrics": state["metrics"]}
    model.save(out, info)
    _write_reference(out, task, config, model)
    first_frames = np.flatnonzero(np.diff(frames["episode"], prepend=-1) != 0)
    shown = [row for row in first_frames if test[row] and frames["success"][frames["episode"][row]]]
    plot_affordance(out / "affordance.png", model, frames, labels, shown[0] if shown else first_frames[-1], task)
    return info


def _write_reference(out: Path, task: str, config: VTAConfig, model) -> None:
    """Evaluation seed 0's first cloud (network inputs) and the VTA's affordance on it (a test
    reloads the folder and checks it)."""
    from policy.rollout.episodes import make_env
    from policy.student.inputs import normalised_points, student_cloud

    observation, _ = make_env(task, "full", cloud=student_cloud(config.points)).reset(seed=0)
    write_json_atomic(out / "reference.json", {
        "task": task, "seed": 0, "points": normalised_points(observation).astype(float).tolist(),
        "one_hot": np.asarray(observation["cloud_features"], dtype=float).tolist(),
        "mask": np.asarray(observation["cloud_mask"], dtype=int).tolist(),
        "affordance": model.predict(observation).astype(float).tolist()})


def _save_checkpoint(out: Path, task, config, teacher, model, optimiser, rng, state) -> None:
    write_torch_atomic(out / "checkpoint.pt", {
        "task": task, "teacher": teacher, "config": asdict(config), "network": model.network.state_dict(),
        "optimiser": optimiser.state_dict(), "rng": rng.bit_generator.state, "state": state})


def _load_checkpoint(out: Path, task, config, teacher, model, optimiser, rng) -> dict:
    import torch

    try:
        checkpoint = torch.load(out / "checkpoint.pt", map_location="cpu", weights_only=False)
    except (OSError, RuntimeError) as error:
        raise ValueError(f"resume: no readable VTA checkpoint in {str(out)!r} ({error})") from error
    if checkpoint["task"] != task or not same_source(checkpoint["teacher"], teacher):
        raise ValueError(f"resume: the checkpoint in {str(out)!r} is of task {checkpoint['task']!r} and teacher "
                         f"{checkpoint['teacher']!r}, not {task!r} and {teacher!r}")
    check_only_steps_changed(asdict(VTAConfig(**checkpoint["config"])), asdict(config))
    model.network.load_state_dict(checkpoint["network"])
    optimiser.load_state_dict(checkpoint["optimiser"])
    rng.bit_generator.state = checkpoint["rng"]
    state = checkpoint["state"]
    state.setdefault("resumed_with", [])
    return state


def _write_log(out: Path, log: list) -> None:
    write_csv_atomic(out / "training.csv", LOG_COLUMNS, log)


def plot_affordance(path: Path, model, frames: dict, labels: np.ndarray, row: int, task: str) -> Path:
    """Frame ``row`` (a held-out episode's first, before contact), its cloud coloured by the
    label (left) and by the prediction (right), seen from above; tactile points marked."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    score = predict_frames(model, frames, np.array([row]))[0]
    real = frames["mask"][row]
    cloud = frames["clouds"][row][real]
    tactile = frames["one_hot"][row][real][:, 1] > 0
    figure, axes = plt.subplots(1, 2, figsize=(9, 4), sharex=True, sharey=True)
    for axis, values, title in ((axes[0], labels[row][real], f"{model.label} label"),
                                (axes[1], score[real], "VTA prediction")):
        image = axis.scatter(cloud[:, 0], cloud[:, 1], c=values, s=6, cmap="viridis", vmin=0, vmax=1)
        if tactile.any():
            axis.scatter(cloud[tactile, 0], cloud[tactile, 1], marker="x", s=14, c="red", label="tactile points")
            axis.legend(fontsize=7, loc="upper right")
        axis.set_title(title)
        axis.set_xlabel("x (m)")
        axis.set_aspect("equal")
    axes[0].set_ylabel("y (m)")
    figure.colorbar(image, ax=axes, shrink=0.8, label="affordance")
    figure.suptitle(f"{task}: held-out cloud, step 0 of its episode (seen from above)")
    try:
        return save_figure_atomic(figure, path, dpi=110, bbox_inches="tight")
    finally:
        plt.close(figure)


"""Training the wrench CNN on a simulated dataset, and fitting the linear baseline.

Reads top to bottom: seed everything, split off a validation set, standardise the labels, run
AdamW with a cosine learning-rate schedule, fit the linear baseline on the training features,
save checkpoint and curve, and return the validation predictions (on which
`calibration.gelsight_commands` fits the affine adjustment).
"""

from __future__ import annotations

import random
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from tactile.files import save_figure_atomic
from tactile.gelsight import baseline
from tactile.gelsight.dataset import Dataset
from tactile.gelsight.geometry import PadGeometry
from tactile.gelsight.network import NetworkConfig, WrenchCNN, preprocess, save_checkpoint
from tactile.progress import progress_bar

CHUNK = 256  # samples preprocessed at once (bounds the float32 memory of a full-resolution chunk)


class TrainingDiverged(ValueError):
    """The loss became NaN or inf: training stops and writes nothing."""


@dataclass(frozen=True)
class TrainConfig:
    """Hyperparameters of a training run.

    Attributes:
        epochs: passes over the training split.
        batch_size: samples per step.
        learning_rate: peak AdamW learning rate (cosine decay to zero).
        weight_decay: AdamW weight decay.
        validation_fraction: share of the samples held out for validation and the adjustment fit.
        seed: seeds numpy, Python's random and torch.
        threads: torch CPU threads.
        network: layer sizes.
        axis_weights: weight of each standardised wrench axis (Fx Fy Fz Tx Ty Tz) in the loss.
        relative_loss_floor: N; when > 0 each press's squared error is weighed by
            ``1 / max(|F|, floor)**2`` (weighted least squares for errors that grow in proportion
            to the load, so that light and heavy presses count by their relative error; weights
            scaled to a mean of 1 over the training split, the validation loss weighed alike);
            0 (the default) weighs every press alike.
    """

    epochs: int = 24
    batch_size: int = 64
    learning_rate: float = 2e-3
    weight_decay: float = 1e-4
    validation_fraction: float = 0.1
    seed: int = 0
    threads: int = 2
    network: NetworkConfig = field(default_factory=NetworkConfig)
    axis_weights: tuple = (1.0, 1.0, 8.0, 1.0, 1.0, 1.0)
    relative_loss_floor: float = 0.0

    def __post_init__(self):
        for name in ("epochs", "batch_size", "threads"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name}: expected a positive integer, got {value!r}")
        if not 0 < self.validation_fraction < 1:
            raise ValueError(f"validation_fraction: expected a number in (0, 1), got {self.validation_fraction!r}")
        if len(self.axis_weights) != 6 or not all(np.isfinite(w) and w >= 0 for w in self.axis_weights):
            raise ValueError(f"axis_weights: expected six non-negative numbers, got {self.axis_weights!r}")
        if not (np.isfinite(self.relative_loss_floor) and self.relative_loss_floor >= 0):
            raise ValueError(f"relative_loss_floor: expected a finite force >= 0 N, got {self.relative_loss_floor!r}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate: expected > 0, got {self.learning_rate!r}")


def check_training_data(data: Dataset, config: TrainConfig) -> None:
    """Refuse data the network cannot learn from, before any work: images that are not uint8 RGB of
    the network's size (float images in [0, 1] included), references of another shape, NaN or inf
    labels. ``ValueError`` naming the array and the sample."""
    rows, columns = config.network.image_shape
    for name in ("images", "references"):
        array = getattr(data, name)
        if array.dtype != np.uint8:
            hint = " (scaled to [0, 1]?)" if array.dtype.kind == "f" else ""
            raise ValueError(f"data: {name}: expected uint8 RGB images (grey levels 0-255), got {array.dtype}{hint}")
        if array.ndim != 4 or tuple(array.shape[1:]) != (rows, columns, 3):
            raise ValueError(f"data: {name}: expected (N, {rows}, {columns}, 3) images for the network, got shape "
                             f"{tuple(array.shape)}")
    wrenches = np.asarray(data.wrenches)
    if wrenches.ndim != 2 or wrenches.shape != (len(data.images), 6):
        raise ValueError(f"data: wrenches: expected ({len(data.images)}, 6) labels in N and N*m, got {wrenches.shape}")
    finite = np.isfinite(wrenches).all(axis=1)
    if not finite.all():
        raise ValueError(f"data: wrenches: sample {int(np.argmin(finite))} has a NaN or inf label "
                         f"({int((~finite).sum())} samples in all)")


def _inputs(data: Dataset, indices: np.ndarray, config: TrainConfig) -> torch.Tensor:
    """(len(indices), 3 or 4, H/2, W/2) float16 network inputs, built chunk by chunk."""
    height = config.network.height_channel
    parts = [preprocess(data.images[chunk], data.references[chunk], height).half()
             for chunk in np.array_split(np.sort(indices), max(1, len(indices) // CHUNK))]
    order = np.argsort(np.argsort(indices))  # back to the order of ``indices``
    return torch.cat(parts)[torch.from_numpy(order)]


def _predict(model: WrenchCNN, inputs: torch.Tensor, batch: int) -> np.ndarray:
    model.eval()
    with torch.no_grad():
        out = [model(inputs[i:i + batch].float()) * model.label_std + model.label_mean
               for i in range(0, len(inputs), batch)]
    return torch.cat(out).double().numpy()


def press_weights(wrenches: torch.Tensor, floor: float, scale: float | None = None) -> tuple[torch.Tensor, float]:
    """(B,) loss weights ``scale / max(|F|, floor)**2`` of (B, 6) wrenches (N, N*m), and the scale;
    ``scale`` None makes their mean 1. ``floor`` 0: all ones (`TrainConfig.relative_loss_floor`)."""
    if floor == 0:
        return torch.ones(len(wrenches)), 1.0
    raw = 1.0 / torch.linalg.vector_norm(wrenches[:, :3], dim=1).clamp_min(floor) ** 2
    scale = float(1.0 / raw.mean()) if scale is None else scale
    return raw * scale, scale


def train(data: Dataset, config: TrainConfig, out_dir, command: str = "", progress: bool = True) -> dict:
    """Train on ``data`` and write ``wrench_cnn.pt`` and ``training_curve.png`` to ``out_dir``.

    Returns the summary: paths, history, parameter count, and the validation split's raw CNN
    outputs ``validation_predictions`` (V, 6) and labels ``validation_labels`` (V, 6), N and N*m.

    Raises:
        ValueError: data the network cannot learn from (`check_training_data`).
        TrainingDiverged: when the loss becomes NaN or inf; nothing is written then (the files
            are written only at the end, from finite weights).
    """
    out_dir = Path(out_dir)
    check_training_data(data, config)
    random.seed(config.seed)
    np.random.seed(config.seed)
    torch.manual_seed(config.seed)
    torch.set_num_threads(config.threads)
    rng = np.random.default_rng(config.seed)

    order = rng.permutation(len(data))
    n_val = max(7, int(round(config.validation_fraction * len(data))))
    if len(data) - n_val < 2:
        raise ValueError(f"data: {len(data)} samples leave {max(len(data) - n_val, 0)} for training after the {n_val} "
                         f"held out for validation; at least {n_val + 2} are needed")
    val_idx, train_idx = order[:n_val], order[n_val:]
    labels = torch.from_numpy(np.asarray(data.wrenches, dtype=np.float32))
    x_train, x_val = _inputs(data, train_idx, config), _inputs(data, val_idx, config)
    y_train, y_val = labels[train_idx], labels[val_idx]

    model = WrenchCNN(config.network)
    model.label_mean.copy_(y_train.mean(0))
    model.label_std.copy_(y_train.std(0).clamp_min(1e-6))
    optimizer = torch.optim.AdamW(model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    steps_per_epoch = -(-len(train_idx) // config.batch_size)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimizer, config.learning_rate,
                                                   total_steps=config.epochs * steps_per_epoch, pct_start=0.1)
    generator = torch.Generator().manual_seed(config.seed)
    weights = torch.tensor(config.axis_weights, dtype=torch.float32)
    train_weights, scale = press_weights(y_train, config.relative_loss_floor)
    val_weights = press_weights(y_val, config.relative_loss_floor, scale)[0].numpy()[:, None]
    history = []
    bar = progress_bar(range(config.epochs), desc="epochs", disable=not progress)
    for epoch in bar:
        model.train()
        total = 0.0
        for step, batch in enumerate(torch.randperm(len(train_idx), generator=generator).split(config.batch_size)):
            loss = model.loss(x_train[batch].float(), y_train[batch], weights, train_weights[batch])
            if not bool(torch.isfinite(loss)):
                raise TrainingDiverged(
                    f"training diverged: the loss is {loss.item()} at epoch {epoch + 1}, step {step + 1} "
                    f"(learning rate {schedule.get_last_lr()[0]:.3g}); nothing was written. Lower --learning-rate "
                    "or check the data")
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            schedule.step()
            total += loss.item() * len(batch)
        val_pred = _predict(model, x_val, 256)
        val_loss = float(np.mean(val_weights * ((val_pred - y_val.numpy()) / model.label_std.numpy()) ** 2))
        if not np.isfinite(val_loss):
            raise TrainingDiverged(f"training diverged: the validation loss is {val_loss} after epoch {epoch + 1}; "
                                   "nothing was written. Lower --learning-rate or check the data")
        history.append({"epoch": epoch + 1, "train_loss": total / len(train_idx), "val_loss": val_loss})
        bar.set_postfix(train=f"{history[-1]['train_loss']:.4f}", val=f"{val_loss:.4f}")

    val_pred = _predict(model, x_val, 256)
    geometry = PadGeometry(width_px=config.network.image_shape[1], height_px=config.network.image_shape[0])
    train_features = np.concatenate([baseline.features(data.images[c], data.references[c], geometry)
                                     for c in np.array_split(np.sort(train_idx), max(1, len(train_idx) // CHUNK))])
    baseline_coefficients = baseline.fit(train_features, np.asarray(data.wrenches)[np.sort(train_idx)])
    val_rmse = np.sqrt(np.mean((val_pred - y_val.numpy()) ** 2, axis=0))
    metadata = {"train_config": asdict(config), "command": command, "history": history,
                "dataset": {k: data.meta[k] for k in ("samples", "config", "command")},
                "validation_rmse_raw": val_rmse.tolist(), "baseline_coefficients": baseline_coefficients.tolist(),
                "validation_indices": np.sort(val_idx).tolist()}
    out_dir.mkdir(parents=True, exist_ok=True)
    checkpoint = save_checkpoint(out_dir / "wrench_cnn.pt", model, metadata)
    curve = _plot_curve(history, out_dir / "training_curve.png")
    return {"checkpoint": checkpoint, "curve": curve, "history": history,
            "validation_predictions": val_pred, "validation_labels": y_val.numpy().astype(np.float64),
            "parameters": sum(p.numel() for p in model.parameters())}


def _plot_curve(history: list, path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    figure, axis = plt.subplots(figsize=(5, 3.2))
    epochs = [h["epoch"] for h in history]
    axis.semilogy(epochs, [h["train_loss"] for h in history], label="train")
    axis.semilogy(epochs, [h["val_loss"] for h in history], label="validation")
    axis.set_xlabel("epoch")
    axis.set_ylabel("MSE of standardised wrench")
    axis.legend()
    figure.tight_layout()
    try:
        return save_figure_atomic(figure, path, dpi=100)
    finally:
        plt.close(figure)

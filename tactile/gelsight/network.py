"""The wrench CNN: (image, reference) -> the 6-axis wrench on the pad; checkpoint files.

Input: the colour difference ``image - reference`` averaged over 2 x 2 pixel blocks
(3 x 120 x 160 for the Mini) plus two coordinate channels, so the network can tell where a
contact is (the torques are moments of the contact load about the pad centre). Four strided
convolutions and a two-layer head; outputs are standardised with the training labels' mean and
standard deviation, which the checkpoint stores.
"""

from __future__ import annotations

import io
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

FORMAT_VERSION = 1
KIND = "gelsight_wrench_cnn"
POOL = 2  # pixels averaged per input cell along each axis
DIFFERENCE_SCALE = 1.0 / 32.0  # grey levels -> order-one inputs (contact differences reach ~100)


@dataclass(frozen=True)
class NetworkConfig:
    """Layer sizes: convolution channels (each layer halves the resolution), head width, and the
    (rows, columns) of the image it takes."""

    channels: tuple = (16, 32, 64, 64)
    hidden: int = 64
    image_shape: tuple = (240, 320)

    def __post_init__(self):
        if len(self.channels) < 1 or any(int(c) < 1 for c in self.channels) or int(self.hidden) < 1:
            raise ValueError(f"channels, hidden: expected positive layer sizes, got {self.channels}, {self.hidden}")
        if len(self.image_shape) != 2 or any(s % POOL for s in self.image_shape):
            raise ValueError(f"image_shape: expected (rows, columns) divisible by {POOL}, got {self.image_shape}")


def preprocess(images: np.ndarray, references: np.ndarray) -> torch.Tensor:
    """(B, H, W, 3) uint8 pairs -> (B, 3, H/2, W/2) float32 scaled, pooled difference."""
    difference = images.astype(np.float32) - references.astype(np.float32)  # (B, H, W, 3)
    b, h, w, c = difference.shape
    pooled = difference.reshape(b, h // POOL, POOL, w // POOL, POOL, c).mean(axis=(2, 4))
    return torch.from_numpy(np.ascontiguousarray(pooled.transpose(0, 3, 1, 2) * DIFFERENCE_SCALE))


class WrenchCNN(nn.Module):
    """Pooled difference (B, 3, H/2, W/2) -> standardised wrench (B, 6)."""

    def __init__(self, config: NetworkConfig):
        super().__init__()
        self.config = config
        layers, previous = [], 3 + 2
        for i, channels in enumerate(config.channels):
            layers += [nn.Conv2d(previous, channels, 5 if i == 0 else 3, stride=2, padding=2 if i == 0 else 1),
                       nn.ReLU()]
            previous = channels
        self.features = nn.Sequential(*layers)
        rows, columns = (s // POOL for s in config.image_shape)
        for _ in config.channels:
            rows, columns = (rows + 1) // 2, (columns + 1) // 2
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(previous * rows * columns, config.hidden), nn.ReLU(),
                                  nn.Linear(config.hidden, 6))
        self.register_buffer("label_mean", torch.zeros(6))
        self.register_buffer("label_std", torch.ones(6))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, _, h, w = x.shape
        ys = torch.linspace(-1, 1, h, dtype=x.dtype).view(1, 1, h, 1).expand(b, 1, h, w)
        xs = torch.linspace(-1, 1, w, dtype=x.dtype).view(1, 1, 1, w).expand(b, 1, h, w)
        return self.head(self.features(torch.cat([x, xs, ys], dim=1)))  # (B, 6)

    def loss(self, x: torch.Tensor, wrenches: torch.Tensor) -> torch.Tensor:
        """Mean squared error of standardised wrenches; ``wrenches`` (B, 6) in N, N*m."""
        return F.mse_loss(self(x), (wrenches - self.label_mean) / self.label_std)

    @torch.no_grad()
    def predict(self, images: np.ndarray, references: np.ndarray, batch: int = 64) -> np.ndarray:
        """(B, H, W, 3) uint8 image and reference stacks -> (B, 6) float64 wrench, N and N*m."""
        self.eval()
        out = [self(preprocess(images[i:i + batch], references[i:i + batch])) * self.label_std + self.label_mean
               for i in range(0, len(images), batch)]
        return torch.cat(out).double().numpy()


def save_checkpoint(path, model: WrenchCNN, metadata: dict) -> Path:
    """Write weights, network config and ``metadata`` (training config, metrics, command) atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"format_version": FORMAT_VERSION, "kind": KIND, "network": asdict(model.config),
               "state_dict": {k: v.detach().clone() for k, v in model.state_dict().items()}, "metadata": metadata}
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    temporary = path.with_name(f".{path.name}.tmp")
    temporary.write_bytes(buffer.getvalue())
    os.replace(temporary, path)
    return path


def load_checkpoint(path) -> tuple[WrenchCNN, dict]:
    """Read a checkpoint written by ``save_checkpoint``; ``ValueError`` when missing, corrupt or foreign."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"checkpoint: no file at {str(path)!r}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises many types for a damaged file
        raise ValueError(f"checkpoint: {str(path)!r} is not a readable torch checkpoint ({error})") from error
    if not isinstance(payload, dict) or payload.get("kind") != KIND or payload.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"checkpoint: {str(path)!r} is not a {KIND} checkpoint of format {FORMAT_VERSION}")
    network = payload["network"]
    model = WrenchCNN(NetworkConfig(tuple(network["channels"]), network["hidden"], tuple(network["image_shape"])))
    try:
        model.load_state_dict(payload["state_dict"])
    except (RuntimeError, KeyError) as error:
        raise ValueError(f"checkpoint: weights in {str(path)!r} do not match the network: {error}") from error
    model.eval()
    return model, payload["metadata"]

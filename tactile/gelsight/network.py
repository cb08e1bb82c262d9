"""The wrench CNN: (image, reference) -> the 6-axis wrench on the pad; checkpoint files.

Input: the colour difference ``image - reference`` averaged over 2 x 2 pixel blocks
(3 x 120 x 160 for the Mini) and, as a fourth channel (format 2, ``height_channel``), the
gel's indentation that ``contact.binned_surface_height`` reconstructs from the pair by
photometric stereo and a Poisson solve, on the same grid. The normal force is about the
integral of the indentation, which the colour difference gives only through the shading of
the surface slopes; the height channel gives it directly. Strided convolutions with batch normalisation map it to a
coarse grid of cells, and a 1 x 1 convolution gives every cell a force density ``f`` (3, N)
and a local torque ``tau`` (3, N*m). The wrench is their sum, with the moments of the cell
forces about the pad centre: ``F = sum f``, ``T = sum (r x f) + sum tau``, ``r`` the cell's
(x, y, 0) in m. The head is thus translation-equivariant and a larger contact adds more
force, which is what lets it carry over to shapes and places it was not trained on.
Outputs are standardised with the training labels' mean and standard deviation, which the
checkpoint stores. Format 1 checkpoints (colour difference only) still load, as networks
without the height channel.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn

from tactile.files import write_torch_atomic
from tactile.gelsight.contact import binned_surface_height
from tactile.gelsight.geometry import METRES_PER_PIXEL

FORMAT_VERSION = 2
READABLE_FORMATS = (1, 2)  # format 1: no height channel
KIND = "gelsight_wrench_cnn"
POOL = 2  # pixels averaged per input cell along each axis
DIFFERENCE_SCALE = 1.0 / 32.0  # grey levels -> order-one inputs (contact differences reach ~100)
STRIDED = 3  # the first three convolutions halve the resolution: cells of 16 pixels, about 1 mm
HEIGHT_SCALE = 0.25  # reconstructed height (relative units, firm presses peak at ~6-8) -> order one


@dataclass(frozen=True)
class NetworkConfig:
    """Layer sizes: convolution channels (the first ``STRIDED`` halve the resolution), width of
    the per-cell head, the (rows, columns) of the image it takes, and whether the reconstructed
    gel height is a fourth input channel."""

    channels: tuple = (16, 32, 64, 64)
    hidden: int = 64
    image_shape: tuple = (240, 320)
    height_channel: bool = True

    @property
    def input_channels(self) -> int:
        return 4 if self.height_channel else 3

    def __post_init__(self):
        if len(self.channels) < 1 or any(int(c) < 1 for c in self.channels) or int(self.hidden) < 1:
            raise ValueError(f"channels, hidden: expected positive layer sizes, got {self.channels}, {self.hidden}")
        if len(self.image_shape) != 2 or any(s % POOL for s in self.image_shape):
            raise ValueError(f"image_shape: expected (rows, columns) divisible by {POOL}, got {self.image_shape}")


def preprocess(images: np.ndarray, references: np.ndarray, height: bool = True,
               binned_heights: np.ndarray | None = None) -> torch.Tensor:
    """(B, H, W, 3) uint8 pairs -> (B, 3, H/2, W/2) float32 scaled, pooled difference, and with
    ``height`` the scaled reconstructed gel height as a fourth channel: (B, 4, H/2, W/2).
    ``binned_heights`` (B, ...): the pairs' ``binned_surface_height`` (default `ContactConfig`)
    when the caller has them already."""
    difference = images.astype(np.float32) - references.astype(np.float32)  # (B, H, W, 3)
    b, h, w, c = difference.shape
    # The POOL x POOL block means as a sum of strided views (numpy's mean over the two block
    # axes of a reshaped array is several times slower).
    pooled = sum(difference[:, i::POOL, j::POOL] for i in range(POOL) for j in range(POOL)) * (1.0 / POOL**2)
    out = np.empty((b, c + int(height), h // POOL, w // POOL), dtype=np.float32)
    out[:, :c] = pooled.transpose(0, 3, 1, 2) * DIFFERENCE_SCALE
    if height:
        for i in range(b):
            relief = (binned_surface_height(np.asarray(images[i]), np.asarray(references[i]))
                      if binned_heights is None else np.asarray(binned_heights[i], dtype=np.float32))
            if relief.shape != (h // POOL, w // POOL):  # images whose sides are not multiples of 4
                relief = cv2.resize(relief, (w // POOL, h // POOL), interpolation=cv2.INTER_LINEAR)
            out[i, c] = relief * HEIGHT_SCALE
    return torch.from_numpy(out)


class WrenchCNN(nn.Module):
    """Network input (B, 3 or 4, H/2, W/2) from ``preprocess`` -> standardised wrench (B, 6)."""

    def __init__(self, config: NetworkConfig):
        super().__init__()
        self.config = config
        layers, previous = [], config.input_channels
        for i, channels in enumerate(config.channels):
            stride = 2 if i < STRIDED else 1
            layers += [nn.Conv2d(previous, channels, 5 if i == 0 else 3, stride=stride, padding=2 if i == 0 else 1,
                                 bias=False), nn.BatchNorm2d(channels), nn.ReLU()]
            previous = channels
        self.features = nn.Sequential(*layers, nn.Conv2d(previous, config.hidden, 1), nn.ReLU(),
                                      nn.Conv2d(config.hidden, 6, 1))
        rows, columns = config.image_shape
        pitch = METRES_PER_PIXEL * POOL * 2 ** min(STRIDED, len(config.channels))  # m per output cell
        cells = (rows // POOL // 2 ** min(STRIDED, len(config.channels)),
                 columns // POOL // 2 ** min(STRIDED, len(config.channels)))
        y = (torch.arange(cells[0], dtype=torch.float32) + 0.5 - cells[0] / 2) * pitch
        x = (torch.arange(cells[1], dtype=torch.float32) + 0.5 - cells[1] / 2) * pitch
        self.register_buffer("cell_x", x.view(1, 1, -1).expand(1, cells[0], -1).clone())  # (1, h, w) m
        self.register_buffer("cell_y", y.view(1, -1, 1).expand(1, -1, cells[1]).clone())
        self.register_buffer("density_scale", torch.tensor([1e-2] * 3 + [1e-4] * 3))  # N, N*m per cell
        self.register_buffer("label_mean", torch.zeros(6))
        self.register_buffer("label_std", torch.ones(6))

    def wrench(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 3 or 4, H/2, W/2) -> (B, 6) wrench in N and N*m."""
        cells = self.features(x) * self.density_scale.view(1, 6, 1, 1)  # (B, 6, h, w)
        f, tau = cells[:, :3], cells[:, 3:]
        force = f.sum(dim=(2, 3))  # (B, 3)
        moment = torch.stack([(self.cell_y * f[:, 2]).sum(dim=(1, 2)), -(self.cell_x * f[:, 2]).sum(dim=(1, 2)),
                              (self.cell_x * f[:, 1] - self.cell_y * f[:, 0]).sum(dim=(1, 2))], dim=1)
        return torch.cat([force, moment + tau.sum(dim=(2, 3))], dim=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (self.wrench(x) - self.label_mean) / self.label_std  # (B, 6)

    def loss(self, x: torch.Tensor, wrenches: torch.Tensor, weights: torch.Tensor | None = None,
             press_weights: torch.Tensor | None = None) -> torch.Tensor:
        """Mean squared error of standardised wrenches, each axis times ``weights`` (6,) when given
        (then divided by their mean), each press times ``press_weights`` (B,) when given;
        ``wrenches`` (B, 6) in N, N*m."""
        squared = (self(x) - (wrenches - self.label_mean) / self.label_std) ** 2
        if press_weights is not None:
            squared = squared * press_weights[:, None]
        if weights is None:
            return squared.mean()
        return (squared * weights).mean() / weights.mean()

    @torch.no_grad()
    def predict(self, images: np.ndarray, references: np.ndarray, batch: int = 64,
                binned_heights: np.ndarray | None = None) -> np.ndarray:
        """(B, H, W, 3) uint8 image and reference stacks -> (B, 6) float64 wrench, N and N*m;
        ``binned_heights`` as for `preprocess`."""
        self.eval()
        out = [self(preprocess(images[i:i + batch], references[i:i + batch], self.config.height_channel,
                               None if binned_heights is None else binned_heights[i:i + batch]))
               * self.label_std + self.label_mean
               for i in range(0, len(images), batch)]
        return torch.cat(out).double().numpy()


def weights_checksum(state_dict: dict) -> str:
    """SHA-256 (hex) of a state dict's names, dtypes, shapes and bytes, in name order."""
    digest = hashlib.sha256()
    for name in sorted(state_dict):
        tensor = state_dict[name].detach().cpu().contiguous()
        digest.update(f"{name}|{tensor.dtype}|{tuple(tensor.shape)}|".encode())
        digest.update(tensor.numpy().tobytes() if tensor.dtype != torch.bfloat16 else tensor.float().numpy().tobytes())
    return digest.hexdigest()


def _non_finite(state_dict: dict) -> str | None:
    """The name of the first floating-point tensor holding NaN or inf, or None."""
    for name, tensor in state_dict.items():
        if torch.is_tensor(tensor) and tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            return name
    return None


def save_checkpoint(path, model: WrenchCNN, metadata: dict) -> Path:
    """Write weights, network config and ``metadata`` (training config, metrics, command) atomically,
    with the weights' checksum (verified by `load_checkpoint`). Refuses weights holding NaN or inf."""
    state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    bad = _non_finite(state)
    if bad is not None:
        raise ValueError(f"checkpoint: not written to {str(path)!r}, weights {bad!r} hold NaN or inf (the training "
                         "diverged)")
    payload = {"format_version": FORMAT_VERSION, "kind": KIND, "network": asdict(model.config),
               "state_dict": state, "metadata": metadata, "checksum": weights_checksum(state)}
    return write_torch_atomic(path, payload)


def load_checkpoint(path) -> tuple[WrenchCNN, dict]:
    """Read a checkpoint written by ``save_checkpoint`` (format 2, or format 1: no height channel);
    ``ValueError`` when missing, corrupt, foreign, of another format, when its weights do not match
    their checksum (checkpoints written before checksums were recorded carry none and load as
    before) or hold NaN or inf."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"checkpoint: no file at {str(path)!r}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises many types for a damaged file
        raise ValueError(f"checkpoint: {str(path)!r} is not a readable torch checkpoint ({error})") from error
    if not isinstance(payload, dict) or payload.get("kind") != KIND:
        raise ValueError(f"checkpoint: {str(path)!r} is not a {KIND} checkpoint")
    version = payload.get("format_version")
    if version not in READABLE_FORMATS:
        raise ValueError(f"checkpoint: {str(path)!r} has format {version!r}; this code reads formats "
                         f"{', '.join(map(str, READABLE_FORMATS))}")
    state = payload.get("state_dict")
    if not isinstance(state, dict) or not all(torch.is_tensor(v) for v in state.values()):
        raise ValueError(f"checkpoint: {str(path)!r} holds no weights (state_dict)")
    if "checksum" in payload and payload["checksum"] != weights_checksum(state):
        raise ValueError(f"checkpoint: {str(path)!r} fails its checksum: the weights were damaged or changed after "
                         "it was written")
    bad = _non_finite(state)
    if bad is not None:
        raise ValueError(f"checkpoint: {str(path)!r} has NaN or inf in its weights ({bad!r}); a diverged training?")
    try:
        network = payload["network"]
        height = bool(network.get("height_channel", False)) if version >= 2 else False
        model = WrenchCNN(NetworkConfig(tuple(network["channels"]), network["hidden"], tuple(network["image_shape"]),
                                        height))
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise ValueError(f"checkpoint: {str(path)!r} has a malformed network section ({error!r})") from error
    try:
        model.load_state_dict(state)
    except (RuntimeError, KeyError) as error:
        raise ValueError(f"checkpoint: weights in {str(path)!r} do not match the network: {error}") from error
    model.eval()
    return model, payload.get("metadata", {})

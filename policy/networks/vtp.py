"""VTP, the TARS student: a PointNet over the visuo-tactile cloud, proprioception, an MLP and a
Gaussian-mixture action head.

Per point the encoder reads 6 numbers: xyz (normalised, `policy.student.inputs`) and three
features ``[affordance, tactile, visual]``. Shared layers 6 -> 64 -> 128 -> 256 (each
``Linear -> LayerNorm -> ReLU`` but the last) are max-pooled over the *real* points only
(``mask``): an empty tactile slot cannot change the output, whatever numbers it holds, and the
encoder is invariant to the order of the points. The pooled 256 go through 256 -> ``latent``,
are concatenated with the normalised proprioception and pass an MLP to the head. With
``auxiliary_input`` the auxiliary head's estimate (trained on privileged targets, see
`policy.learn.dagger`) joins that concatenation: the student acts on its own reading of where the
object and the goal are, as the teacher acts on the true ones.

The head is a mixture of ``components`` diagonal Gaussians over the 5-D action. The paper's
scale is ``exp(.)``, unbounded below, so the negative log-likelihood of a component that
collapses onto one training action diverges to minus infinity; here each scale is
``softplus(.) + scale_floor`` (robomimic's remedy is the same floor), which bounds the density,
hence the NLL from below. Means are ``tanh(.)``, inside the action box. `act` either samples
(the paper's test-time rule) or returns the mean of the most likely component.

BatchNorm (the TARS code's choice) is replaced by LayerNorm: with batch statistics a single
cloud at inference would not see what a training batch saw, and the padded slots would leak into
the statistics.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn import functional

POINT_FEATURES = 3  # [affordance, tactile, visual]


@dataclass(frozen=True)
class VTPConfig:
    """Shape of the student network.

    Attributes:
        proprio_dim: entries of the proprioception vector (`policy.student.inputs.PROPRIO_DIM`).
        action_dim: entries of the action.
        point_widths: widths of the shared per-point layers after the 6 inputs.
        latent: width of the cloud's code after the pooled features.
        hidden: widths of the MLP on [cloud code, proprioception].
        components: Gaussians in the action mixture.
        scale_floor: smallest standard deviation of a component (action units).
        auxiliary_outputs: width of an auxiliary head on the cloud code (0: none), trained on
            privileged targets (`policy.learn.dagger`).
        auxiliary_input: the auxiliary head's output (computed from the cloud alone) is an input
            of the MLP too; False: the head only shapes the cloud code.
    """

    proprio_dim: int = 23
    action_dim: int = 5
    point_widths: tuple = (64, 128, 256)
    latent: int = 256
    hidden: tuple = (512, 512, 512)
    components: int = 8
    scale_floor: float = 0.02
    auxiliary_outputs: int = 0
    auxiliary_input: bool = False

    def __post_init__(self):
        if self.auxiliary_input is not False and (self.auxiliary_input is not True or not self.auxiliary_outputs):
            raise ValueError(f"auxiliary_input: expected a bool, True only with an auxiliary head "
                             f"(auxiliary_outputs > 0), got {self.auxiliary_input!r} with auxiliary_outputs "
                             f"{self.auxiliary_outputs!r}")
        if isinstance(self.auxiliary_outputs, bool) or not isinstance(self.auxiliary_outputs, int) \
                or self.auxiliary_outputs < 0:
            raise ValueError(f"auxiliary_outputs: expected a non-negative integer, got {self.auxiliary_outputs!r}")
        for name in ("proprio_dim", "action_dim", "latent", "components"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}: expected a positive integer, got {value!r}")
        for name in ("point_widths", "hidden"):
            widths = getattr(self, name)
            if not widths or any(isinstance(w, bool) or not isinstance(w, int) or w < 1 for w in widths):
                raise ValueError(f"{name}: expected a non-empty tuple of positive widths, got {widths!r}")
        if not (isinstance(self.scale_floor, (int, float)) and 0 < self.scale_floor < 1):
            raise ValueError(f"scale_floor: expected a standard deviation in (0, 1), got {self.scale_floor!r}")

    @classmethod
    def from_dict(cls, data: dict) -> "VTPConfig":
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})

    def to_dict(self) -> dict:
        return asdict(self)


def _layers(widths, first: int, last_plain: bool) -> nn.Sequential:
    """``Linear -> LayerNorm -> ReLU`` per width (the last one a bare Linear if ``last_plain``)."""
    modules, size = [], first
    for k, width in enumerate(widths):
        modules.append(nn.Linear(size, width))
        if not (last_plain and k == len(widths) - 1):
            modules += [nn.LayerNorm(width), nn.ReLU()]
        size = width
    return nn.Sequential(*modules)


class PointNetEncoder(nn.Module):
    """Cloud (B, N, 3) + features (B, N, 3) + mask (B, N) -> code (B, latent)."""

    def __init__(self, config: VTPConfig):
        super().__init__()
        self.points = _layers(config.point_widths, 3 + POINT_FEATURES, last_plain=True)
        width = config.point_widths[-1]
        self.project = nn.Sequential(nn.ReLU(), nn.Linear(width, width), nn.ReLU(), nn.Linear(width, config.latent))

    def forward(self, points: torch.Tensor, features: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        per_point = self.points(torch.cat([points, features], dim=-1))  # (B, N, W)
        per_point = per_point.masked_fill(~mask[..., None], -torch.inf)
        pooled = per_point.max(dim=1).values
        pooled = torch.where(torch.isfinite(pooled), pooled, torch.zeros_like(pooled))  # a cloud with no real point
        return self.project(pooled)


@dataclass
class Mixture:
    """A batch of Gaussian mixtures: ``logits`` (B, K), ``means`` and ``scales`` (B, K, A)."""

    logits: torch.Tensor
    means: torch.Tensor
    scales: torch.Tensor

    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        """(B,) log density of ``actions`` (B, A)."""
        z = (actions[:, None, :] - self.means) / self.scales
        per_component = (-0.5 * z.square() - torch.log(self.scales) - 0.5 * math.log(2 * math.pi)).sum(-1)
        return torch.logsumexp(functional.log_softmax(self.logits, dim=-1) + per_component, dim=-1)

    def mode(self) -> torch.Tensor:
        """(B, A) the mean of each mixture's most likely component."""
        best = self.logits.argmax(dim=-1)
        return self.means[torch.arange(len(best)), best]

    def sample(self, generator: torch.Generator | None = None) -> torch.Tensor:
        """(B, A) one draw per mixture, clipped to the action box [-1, 1]."""
        probabilities = functional.softmax(self.logits, dim=-1)
        chosen = torch.multinomial(probabilities, 1, generator=generator)[:, 0]
        index = torch.arange(len(chosen))
        noise = torch.randn(self.means[index, chosen].shape, generator=generator)
        return (self.means[index, chosen] + self.scales[index, chosen] * noise).clamp(-1.0, 1.0)


class VTPNetwork(nn.Module):
    """The student: ``forward(points, features, mask, proprio) -> Mixture``.

    Args of ``forward``: points (B, N, 3) float32 normalised xyz, features (B, N, 3) float32,
    mask (B, N) bool (True on real points), proprio (B, proprio_dim) float32 raw
    proprioception (normalised inside with the stored ``proprio_mean`` / ``proprio_std``).
    ``forward`` is `mixture` of the encoder's code; `auxiliary` reads the same code (B,
    auxiliary_outputs) when the config asks for the head (and `mixture` reads its output too with
    ``auxiliary_input``).
    """

    def __init__(self, config: VTPConfig):
        super().__init__()
        self.config = config
        self.encoder = PointNetEncoder(config)
        estimate = config.auxiliary_outputs if config.auxiliary_input else 0
        self.trunk = _layers(config.hidden, config.latent + config.proprio_dim + estimate, last_plain=False)
        k, a = config.components, config.action_dim
        self.head = nn.Linear(config.hidden[-1], k * (1 + 2 * a))
        if config.auxiliary_outputs:
            self.auxiliary_head = nn.Linear(config.latent, config.auxiliary_outputs)
        self.register_buffer("proprio_mean", torch.zeros(config.proprio_dim))
        self.register_buffer("proprio_std", torch.ones(config.proprio_dim))

    def set_normalisation(self, proprio: torch.Tensor) -> None:
        """Fix the proprioception's mean and standard deviation from samples (M, proprio_dim)."""
        self.proprio_mean.copy_(proprio.mean(0))
        self.proprio_std.copy_(proprio.std(0).clamp_min(1e-3))

    def forward(self, points, features, mask, proprio) -> Mixture:
        return self.mixture(self.encoder(points, features, mask), proprio)

    def auxiliary(self, code: torch.Tensor) -> torch.Tensor:
        """(B, auxiliary_outputs) the auxiliary head on the cloud code (B, latent)."""
        if not self.config.auxiliary_outputs:
            raise ValueError("auxiliary: this network has no auxiliary head (auxiliary_outputs 0)")
        return self.auxiliary_head(code)

    def mixture(self, code: torch.Tensor, proprio: torch.Tensor) -> Mixture:
        """The action mixture from the cloud code (B, latent) and raw proprioception."""
        proprio = (proprio - self.proprio_mean) / self.proprio_std
        inputs = [code, proprio] + ([self.auxiliary_head(code)] if self.config.auxiliary_input else [])
        out = self.head(self.trunk(torch.cat(inputs, dim=-1)))
        k, a = self.config.components, self.config.action_dim
        logits, means, scales = out.split([k, k * a, k * a], dim=-1)
        shape = (len(out), k, a)
        return Mixture(logits, torch.tanh(means.reshape(shape)),
                       functional.softplus(scales.reshape(shape)) + self.config.scale_floor)

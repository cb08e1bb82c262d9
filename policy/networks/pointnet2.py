"""PointNet++ per-point segmentation (single-scale grouping) in plain PyTorch, for the VTA network.

Qi et al., "PointNet++: Deep Hierarchical Feature Learning on Point Sets in a Metric Space"
(NeurIPS 2017): set-abstraction (SA) levels sample centroids by farthest-point sampling, group the
points in a ball around each centroid and max-pool a shared MLP over each group;
feature-propagation (FP) levels carry the features back to the finer level by inverse-distance
interpolation over the three nearest coarse points and concatenate the skip features of the finer
level; a per-point head gives one logit per input point.

No custom CUDA ops: sampling and grouping are batched torch ops on exact squared distances
(``topk``, ``index_select``, ``nonzero``; the farthest-point loop runs a few small ops per pick),
so one 640-point cloud runs in a few ms on one CPU thread (``bench/pointnet2_inference.py``).

Clouds of different sizes share a batch through a ``mask`` (True = real point): empty slots are
never sampled nor grouped, may hold any values (NaN included) and get logit 0.0, so they cannot
leak into the real points' outputs. Norms are LayerNorm (per point, per group member), never
BatchNorm, so one cloud's logits do not depend on the rest of its batch.

Two choices differ from the reference CUDA implementation. A ball query keeps the ``count``
*nearest* real points inside the ball, not the first ``count`` in index order, so the network is
equivariant to any reordering of the points that keeps the first real point first (sampling
starts there). And level l's centroids are the first ``centroids[l]`` picks of the one
farthest-point sample of the input, which is what sampling level l-1's centroids from their first
gives (the greedy choice among a prefix of picks is the next pick of that prefix), so one sampling
loop serves every level.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

# Up to this many pairwise distances (batch x N x N) farthest-point sampling precomputes the
# squared-distance table (fewest ops per iteration: fastest for one small cloud, and the table also
# serves the first ball query); above it each iteration computes one row per cloud. Both use the
# same exact `squared_distances`, so the choice changes the time only, never the sample.
_MATRIX_FPS_PAIRS = 1 << 20

# Distances below this (units of xyz) count as coincident in the interpolation: the weight of a
# coincident source point is 1 / _COINCIDENT, which makes its share 1 to within ~1e-11.
_COINCIDENT = 1e-12


@dataclass(frozen=True)
class PointNet2Config:
    """Sizes of a `PointNet2Segmenter` (single-scale grouping, ``len(centroids)`` SA levels).

    Attributes:
        centroids: centroids sampled per SA level, finest first, non-increasing.
        radii: ball radius per SA level, in the units of the xyz given (normalised clouds: ~unit size).
        neighbours: points grouped per centroid per SA level.
        widths: shared-MLP output widths per SA level, one tuple per level.
        fp_widths: feature-propagation MLP widths, one tuple per level, deepest level first.
        head: hidden widths of the per-point head, which then gives one logit.
    """

    centroids: tuple = (256, 64)
    radii: tuple = (0.1, 0.25)
    neighbours: tuple = (16, 16)
    widths: tuple = ((32, 32, 64), (64, 64, 128))
    fp_widths: tuple = ((128, 64), (64, 64))
    head: tuple = (32,)

    def __post_init__(self):
        for name in ("centroids", "radii", "neighbours", "widths", "fp_widths", "head"):
            value = getattr(self, name)
            if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
                raise ValueError(f"{name}: expected a tuple, got {value!r}")
        levels = len(self.centroids)
        if levels == 0:
            raise ValueError("centroids: expected at least one set-abstraction level, got ()")
        for name in ("radii", "neighbours", "widths", "fp_widths"):
            if len(getattr(self, name)) != levels:
                raise ValueError(f"{name}: expected one entry per level ({levels}, as centroids), "
                                 f"got {getattr(self, name)!r}")
        for name in ("centroids", "neighbours", "head"):
            _check_positive_ints(name, getattr(self, name), allow_empty=name == "head")
        for name in ("widths", "fp_widths"):
            for level, level_widths in enumerate(getattr(self, name)):
                _check_positive_ints(f"{name}[{level}]", level_widths, allow_empty=False)
        if any(later > earlier for earlier, later in zip(self.centroids, self.centroids[1:])):
            raise ValueError(f"centroids: expected non-increasing counts (each level samples the previous "
                             f"level's centroids), got {self.centroids!r}")
        for radius in self.radii:
            if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not radius > 0 \
                    or radius == float("inf"):
                raise ValueError(f"radii: expected finite radii > 0, got {self.radii!r}")
        # Lists (as from JSON) become tuples, so configs compare equal and hash.
        for name in ("centroids", "radii", "neighbours", "head"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        for name in ("widths", "fp_widths"):
            object.__setattr__(self, name, tuple(tuple(level) for level in getattr(self, name)))

    def to_dict(self) -> dict:
        """The config as plain data (saved with a checkpoint); `from_dict` inverts it."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> PointNet2Config:
        """A config from `to_dict`'s output (lists accepted for tuples); unknown keys are rejected."""
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"data: unknown PointNet2Config fields {sorted(unknown)}")
        return cls(**data)


def _check_positive_ints(name: str, values, allow_empty: bool) -> None:
    if isinstance(values, (str, bytes)) or not hasattr(values, "__len__") or (not values and not allow_empty) \
            or any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in values):
        raise ValueError(f"{name}: expected a tuple of positive integers, got {values!r}")


def _check_cloud(xyz: torch.Tensor, name: str = "xyz") -> None:
    if not isinstance(xyz, torch.Tensor) or xyz.ndim != 3 or xyz.shape[-1] != 3 or not xyz.is_floating_point():
        raise ValueError(f"{name}: expected a float tensor of shape (B, N, 3), got "
                         f"{getattr(xyz, 'dtype', type(xyz).__name__)} {tuple(getattr(xyz, 'shape', ()))}")
    if xyz.shape[1] == 0:
        raise ValueError(f"{name}: expected at least one point, got shape {tuple(xyz.shape)}")


def _check_mask(mask, xyz: torch.Tensor) -> None:
    if mask is None:
        return
    if not isinstance(mask, torch.Tensor) or mask.dtype != torch.bool or mask.shape != xyz.shape[:2]:
        raise ValueError(f"mask: expected a bool tensor of shape {tuple(xyz.shape[:2])} (True = real point), "
                         f"got {getattr(mask, 'dtype', type(mask).__name__)} {tuple(getattr(mask, 'shape', ()))}")
    empty = (~mask.any(dim=1)).nonzero().flatten()
    if len(empty):
        raise ValueError(f"mask: every cloud needs at least one real point; clouds {empty.tolist()} have none")


def _check_count(count, name: str = "count") -> None:
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ValueError(f"{name}: expected a positive integer, got {count!r}")


def gather_points(values: torch.Tensor, indices: torch.Tensor) -> torch.Tensor:
    """Rows of ``values`` picked per cloud.

    Args:
        values: (B, N, C) any dtype.
        indices: (B, ...) long, in [0, N).

    Returns:
        (B, ..., C): ``out[b, i..., :] = values[b, indices[b, i...], :]``.
    """
    batch, n, channels = values.shape
    if batch > 1:  # one index_select over the flattened batch: far cheaper than gather with an expanded index
        indices = indices + (torch.arange(batch, device=indices.device) * n).view(batch, *[1] * (indices.ndim - 1))
    picked = values.reshape(batch * n, channels).index_select(0, indices.reshape(-1))
    return picked.reshape(*indices.shape, channels)


def squared_distances(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Exact pairwise squared distances ``((ax - bx)^2 + (ay - by)^2) + (az - bz)^2``.

    Computed coordinate by coordinate (not as ``|a|^2 + |b|^2 - 2 a.b``, which loses digits at
    small distances), so entry (i, j) is bitwise the same whatever else is in the batch.

    Args:
        a: (B, M, 3) float, any length unit.
        b: (B, N, 3) float, same unit.

    Returns:
        (B, M, N) float, squared unit.
    """
    return _squared_distances_t(a.transpose(1, 2).contiguous(), b.transpose(1, 2).contiguous())


def _squared_distances_t(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """`squared_distances` of coordinate-major (B, 3, M) and (B, 3, N) -> (B, M, N)."""
    if a.shape[2] == 1:  # one row (the farthest-point loop): fewest ops; the sum adds in the same order
        return (a[..., None] - b[:, :, None]).square_().sum(dim=1)
    squared = (a[:, 0, :, None] - b[:, 0, None, :]).square_()
    squared += (a[:, 1, :, None] - b[:, 1, None, :]).square_()
    squared += (a[:, 2, :, None] - b[:, 2, None, :]).square_()
    return squared


def _fill_empty(xyz: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(B, N, 3) with every empty slot moved onto its cloud's first real point.

    Whatever the slots held (NaN included) never reaches a distance, and a slot that were wrongly
    sampled or grouped would sit on the first centroid, where it would show at once.
    """
    first = mask.to(torch.uint8).argmax(dim=1)  # (B,) argmax keeps the first maximum
    anchor = xyz[torch.arange(xyz.shape[0], device=xyz.device), first]  # (B, 3)
    return torch.where(mask[..., None], xyz, anchor[:, None, :])


def farthest_point_sample(xyz: torch.Tensor, count: int, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Farthest-point sampling: each pick is the real point farthest from those already picked.

    Deterministic: the first pick is each cloud's first real point; ties go to the lower index. A
    cloud with ``k < count`` real points gets its ``k`` picks, then the same picks again in order
    (pick ``j`` is pick ``j mod k``). No gradient flows.

    Args:
        xyz: (B, N, 3) float, any length unit.
        count: picks per cloud, >= 1.
        mask: (B, N) bool, True = real point (default: all real). Only real points are picked;
            empty slots may hold any values.

    Returns:
        (B, count) long, indices into N.
    """
    _check_cloud(xyz)
    _check_count(count)
    _check_mask(mask, xyz)
    with torch.no_grad():
        if mask is not None:
            xyz = _fill_empty(xyz, mask)
        table = squared_distances(xyz, xyz) if _use_table(xyz) else None
        return _farthest_point_loop(xyz, count, mask, table)


def _use_table(xyz: torch.Tensor) -> bool:
    return xyz.shape[0] * xyz.shape[1] ** 2 <= _MATRIX_FPS_PAIRS


def _farthest_point_loop(xyz: torch.Tensor, count: int, mask: torch.Tensor | None,
                         table: torch.Tensor | None) -> torch.Tensor:
    """`farthest_point_sample` on checked, finite input; ``table``: (B, N, N) `squared_distances` or None."""
    batch, n = xyz.shape[:2]
    if mask is None:
        nearest = xyz.new_full((batch, n), float("inf"))  # (B, N) squared distance to the picks so far
        current = torch.zeros(batch, dtype=torch.long, device=xyz.device)
    else:
        # -1 is below any squared distance: an empty slot never becomes the farthest point.
        nearest = torch.where(mask, float("inf"), -1.0).to(xyz.dtype)
        current = mask.to(torch.uint8).argmax(dim=1)  # the first real point (argmax keeps the first maximum)
    if table is not None and batch == 1 and xyz.device.type == "cpu":
        # One cloud on the CPU: the same loop on numpy views of the same memory, whose per-call
        # overhead is a fifth of torch's (the loop is ~2 ops per pick; this is most of its time).
        rows, row = table[0].numpy(), nearest[0].numpy()
        picks = [int(current[0])]
        for _ in range(count - 1):
            np.minimum(row, rows[picks[-1]], out=row)
            picks.append(int(row.argmax()))
        indices = torch.tensor([picks], dtype=torch.long, device=xyz.device)
    else:
        offsets = torch.arange(batch, device=xyz.device) * n
        flat = xyz.reshape(batch * n, 3)
        coordinates = xyz.transpose(1, 2).contiguous()  # (B, 3, N)
        picks = [current]
        for _ in range(count - 1):
            if table is not None:
                distance = table.reshape(batch * n, n).index_select(0, current + offsets)  # (B, N)
            else:
                point = flat.index_select(0, current + offsets)[..., None]  # (B, 3, 1)
                distance = _squared_distances_t(point, coordinates).reshape(batch, n)
            torch.minimum(nearest, distance, out=nearest)
            current = nearest.argmax(dim=1)
            picks.append(current)
        indices = torch.stack(picks, dim=1)  # (B, count)
    if mask is None:
        if n < count:
            indices = indices[:, torch.arange(count, device=xyz.device) % n]
    else:
        real = mask.sum(dim=1, keepdim=True)  # (B, 1)
        if bool((real < count).any()):
            indices = indices.gather(1, torch.arange(count, device=xyz.device).expand(batch, count) % real)
    return indices


def ball_query(xyz: torch.Tensor, centroids: torch.Tensor, radius: float, count: int,
               mask: torch.Tensor | None = None) -> torch.Tensor:
    """Groups of real points around each centroid: the ``count`` nearest within ``radius``.

    A ball holding fewer than ``count`` real points is padded with the nearest real point, so every
    group is non-empty (a centroid taken from ``xyz`` is itself in its ball). Distances are exact;
    ``distance <= radius`` counts as inside; equal distances go to the lower index. No gradient flows.

    Args:
        xyz: (B, N, 3) float, the points to group.
        centroids: (B, M, 3) float, same unit as xyz.
        radius: ball radius > 0, same unit as xyz.
        count: group size, >= 1.
        mask: (B, N) bool, True = real point (default: all real); empty slots are never grouped.

    Returns:
        (B, M, count) long, indices into N; column 0 is the nearest real point, then increasing distance.
    """
    _check_cloud(xyz)
    _check_cloud(centroids, "centroids")
    _check_count(count)
    _check_mask(mask, xyz)
    if centroids.shape[0] != xyz.shape[0]:
        raise ValueError(f"centroids: expected batch {xyz.shape[0]} (as xyz), got shape {tuple(centroids.shape)}")
    if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not radius > 0:
        raise ValueError(f"radius: expected a number > 0, got {radius!r}")
    with torch.no_grad():
        if mask is not None:
            xyz = _fill_empty(xyz, mask)
        return _group_within(squared_distances(centroids, xyz), radius, count, mask)


def _group_within(squared: torch.Tensor, radius: float, count: int, mask: torch.Tensor | None) -> torch.Tensor:
    """`ball_query` from (B, M, N) squared centroid-to-point distances -> (B, M, count) long."""
    batch, m, n = squared.shape
    inside = squared <= radius * radius  # (B, M, N)
    if mask is not None:
        inside &= mask[:, None, :]
    inside = inside.reshape(batch * m, n)
    counts = inside.sum(dim=1)  # (B*M,)
    total = int(counts.sum())
    if total > 4 * batch * m * count:
        # Crowded balls: a per-row top-k is cheaper than sorting every inside pair.
        if mask is not None:
            squared = squared.masked_fill(~mask[:, None, :], float("inf"))
        k = min(count, n)
        nearest, indices = squared.topk(k, dim=2, largest=False, sorted=True)  # (B, M, k)
        indices = torch.where(nearest <= radius * radius, indices, indices[..., :1])
        if k < count:
            indices = torch.cat([indices, indices[..., :1].expand(-1, -1, count - k)], dim=2)
        return indices
    # Sparse balls: sort the inside pairs by (row, distance, index) and keep each row's first `count`.
    rows, columns = inside.nonzero(as_tuple=True)  # row-major: rows, then columns, ascending
    order = squared.reshape(batch * m, n)[rows, columns].argsort(stable=True)
    order = order[rows[order].argsort(stable=True)]
    rows, columns = rows[order], columns[order]
    starts = counts.cumsum(0) - counts  # (B*M,) first sorted pair of each row
    rank = torch.arange(total, device=squared.device) - starts[rows]
    if total:
        first = columns[starts.clamp(max=total - 1)]  # (B*M,) the nearest inside point (rows with any)
    else:
        first = torch.zeros_like(counts)
    if bool((counts == 0).any()):  # a ball with no real point (centroids not from xyz): nearest real point
        outside = squared if mask is None else squared.masked_fill(~mask[:, None, :], float("inf"))
        first = torch.where(counts > 0, first, outside.reshape(batch * m, n).argmin(dim=1))
    groups = first[:, None].repeat(1, count)  # (B*M, count)
    keep = rank < count
    groups[rows[keep], rank[keep]] = columns[keep]
    return groups.reshape(batch, m, count)


def three_nn_interpolate(xyz_dst: torch.Tensor, xyz_src: torch.Tensor, features_src: torch.Tensor) -> torch.Tensor:
    """Features at ``xyz_dst`` by inverse-distance weighting of the three nearest source points.

    ``f(x) = sum_i w_i f_i / sum_i w_i`` with ``w_i = 1 / |x - x_i|`` over the three source points
    nearest to x (all of them when there are fewer): a dst point on a source point gets that
    point's features (to ~1e-11 relative), and the weights sum to 1. The weights are constants to
    autograd (gradient flows to ``features_src`` only).

    Args:
        xyz_dst: (B, N_dst, 3) float, where to interpolate.
        xyz_src: (B, N_src, 3) float, same unit, where the features are known.
        features_src: (B, N_src, C) float.

    Returns:
        (B, N_dst, C), dtype of features_src.
    """
    _check_cloud(xyz_dst, "xyz_dst")
    _check_cloud(xyz_src, "xyz_src")
    if not isinstance(features_src, torch.Tensor) or features_src.ndim != 3 \
            or features_src.shape[:2] != xyz_src.shape[:2]:
        raise ValueError(f"features_src: expected shape {tuple(xyz_src.shape[:2])} + (C,), got "
                         f"{tuple(getattr(features_src, 'shape', ()))}")
    if xyz_dst.shape[0] != xyz_src.shape[0]:
        raise ValueError(f"xyz_dst: expected batch {xyz_src.shape[0]} (as xyz_src), got shape {tuple(xyz_dst.shape)}")
    with torch.no_grad():
        squared = squared_distances(xyz_dst, xyz_src)
    return _interpolate(squared, features_src)


def _interpolate(squared: torch.Tensor, features_src: torch.Tensor) -> torch.Tensor:
    """`three_nn_interpolate` from (B, N_dst, N_src) squared distances and (B, N_src, C) features."""
    with torch.no_grad():
        nearest, indices = squared.topk(min(3, squared.shape[2]), dim=2, largest=False)  # (B, N_dst, k)
        weights = nearest.sqrt_().clamp_min_(_COINCIDENT).reciprocal_()
        weights = (weights / weights.sum(dim=2, keepdim=True)).to(features_src.dtype)
    neighbours = gather_points(features_src, indices)  # (B, N_dst, k, C)
    return (weights[..., None] * neighbours).sum(dim=2)


def _shared_mlp(in_width: int, widths: tuple) -> nn.Sequential:
    """``Linear -> LayerNorm -> ReLU`` per width, applied to the last axis."""
    layers = []
    for width in widths:
        layers += [nn.Linear(in_width, width), nn.LayerNorm(width), nn.ReLU(inplace=True)]
        in_width = width
    return nn.Sequential(*layers)


class SetAbstraction(nn.Module):
    """One SA level: group around given centroids, shared MLP on [relative xyz / radius, features], max-pool."""

    def __init__(self, in_features: int, radius: float, neighbours: int, widths: tuple):
        super().__init__()
        self.radius = float(radius)
        self.neighbours = int(neighbours)
        self.mlp = _shared_mlp(3 + in_features, widths)

    def forward(self, xyz: torch.Tensor, features: torch.Tensor | None, centroids: torch.Tensor,
                squared: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """Centroid features.

        Args:
            xyz: (B, N, 3) points; features: (B, N, C) or None; centroids: (B, M, 3);
            squared: (B, M, N) `squared_distances(centroids, xyz)`; mask: (B, N) bool or None.

        Returns:
            (B, M, widths[-1]).
        """
        groups = _group_within(squared, self.radius, self.neighbours, mask)  # (B, M, K)
        local = (gather_points(xyz, groups) - centroids[:, :, None, :]) / self.radius  # (B, M, K, 3)
        if features is not None:
            local = torch.cat([local, gather_points(features, groups)], dim=-1)  # (B, M, K, 3 + C)
        return self.mlp(local).amax(dim=2)


class FeaturePropagation(nn.Module):
    """One FP level: interpolate coarse features onto the finer points, concatenate skip features, MLP."""

    def __init__(self, coarse_features: int, skip_features: int, widths: tuple):
        super().__init__()
        self.mlp = _shared_mlp(coarse_features + skip_features, widths)

    def forward(self, skip: torch.Tensor | None, coarse: torch.Tensor, squared: torch.Tensor) -> torch.Tensor:
        """Fine features.

        Args:
            skip: (B, N, C_skip) features of the fine points, or None; coarse: (B, M, C) features
            of the coarse points; squared: (B, N, M) `squared_distances(fine xyz, coarse xyz)`.

        Returns:
            (B, N, widths[-1]).
        """
        interpolated = _interpolate(squared, coarse)  # (B, N, C)
        if skip is not None:
            interpolated = torch.cat([interpolated, skip], dim=-1)
        return self.mlp(interpolated)


class PointNet2Segmenter(nn.Module):
    """PointNet++ giving one logit per point (single-scale grouping, LayerNorm).

    Args:
        in_features: per-point input features besides xyz (0: xyz only).
        config: the sizes; see `PointNet2Config`.
    """

    def __init__(self, in_features: int = 0, config: PointNet2Config = PointNet2Config()):
        super().__init__()
        if isinstance(in_features, bool) or not isinstance(in_features, int) or in_features < 0:
            raise ValueError(f"in_features: expected an integer >= 0, got {in_features!r}")
        if not isinstance(config, PointNet2Config):
            raise ValueError(f"config: expected a PointNet2Config, got {type(config).__name__}")
        self.in_features = in_features
        self.config = config
        level_features = [in_features]  # channels per level, input points first
        self.abstractions = nn.ModuleList()
        for radius, neighbours, widths in zip(config.radii, config.neighbours, config.widths):
            self.abstractions.append(SetAbstraction(level_features[-1], radius, neighbours, widths))
            level_features.append(widths[-1])
        self.propagations = nn.ModuleList()
        coarse = level_features[-1]
        for depth, widths in enumerate(config.fp_widths):
            skip = level_features[len(config.centroids) - 1 - depth]
            self.propagations.append(FeaturePropagation(coarse, skip, widths))
            coarse = widths[-1]
        self.head = nn.Sequential(_shared_mlp(coarse, config.head),
                                  nn.Linear(config.head[-1] if config.head else coarse, 1))

    def forward(self, xyz: torch.Tensor, features: torch.Tensor | None = None,
                mask: torch.Tensor | None = None) -> torch.Tensor:
        """Per-point logits.

        Args:
            xyz: (B, N, 3) float, in the units the config's radii are given in; cast to the module's dtype.
            features: (B, N, in_features) float, or None when in_features is 0.
            mask: (B, N) bool, True = real point (default: all real). Empty slots may hold any
                values (NaN included); they are never sampled nor grouped.

        Returns:
            (B, N) logits; exactly 0.0 at empty slots.
        """
        xyz, features = self._checked(xyz, features, mask)
        with torch.no_grad():
            # One farthest-point sample serves every level: level l's centroids are the first
            # centroids[l] picks, which is what sampling level l-1's centroids from its first
            # gives (for clouds with at least centroids[0] distinct real points).
            table = squared_distances(xyz, xyz) if _use_table(xyz) else None  # (B, N, N)
            picks = _farthest_point_loop(xyz, self.config.centroids[0], mask, table)  # (B, M_0)
        levels = [(xyz, features)]  # (xyz, features) per level, input points first
        distances = []  # (B, M_l, N_(l-1)) squared, centroids of level l to the points of the level below
        for level, abstraction in enumerate(self.abstractions):
            below_xyz, below_features = levels[-1]
            with torch.no_grad():
                if level == 0:
                    centroids = gather_points(xyz, picks)  # (B, M_0, 3)
                    squared = gather_points(table, picks) if table is not None else squared_distances(centroids, xyz)
                else:
                    centroids = below_xyz[:, :self.config.centroids[level]]
                    squared = squared_distances(centroids, below_xyz)
            features_here = abstraction(below_xyz, below_features, centroids, squared, mask if level == 0 else None)
            levels.append((centroids, features_here))
            distances.append(squared)

        coarse = levels[-1][1]
        for depth, propagation in enumerate(self.propagations):
            below = len(levels) - 2 - depth
            coarse = propagation(levels[below][1], coarse, distances[below].transpose(1, 2))
        logits = self.head(coarse).squeeze(-1)  # (B, N)
        return logits if mask is None else logits.masked_fill(~mask, 0.0)

    def _checked(self, xyz, features, mask) -> tuple:
        """Inputs validated, cast to the module's dtype, empty slots zeroed: (xyz, features or None)."""
        _check_cloud(xyz)
        _check_mask(mask, xyz)
        dtype = self.head[-1].weight.dtype
        xyz = xyz.to(dtype)
        if self.in_features == 0:
            if features is not None:
                raise ValueError("features: the segmenter was built with in_features=0; expected None, "
                                 f"got shape {tuple(getattr(features, 'shape', ()))}")
        elif not isinstance(features, torch.Tensor) or not features.is_floating_point() \
                or features.shape != (*xyz.shape[:2], self.in_features):
            raise ValueError(f"features: expected a float tensor of shape {(*xyz.shape[:2], self.in_features)}, "
                             f"got {getattr(features, 'dtype', type(features).__name__)} "
                             f"{tuple(getattr(features, 'shape', ()))}")
        else:
            features = features.to(dtype)
        if mask is not None:
            xyz = _fill_empty(xyz, mask)
            features = None if features is None else features.masked_fill(~mask[..., None], 0.0)
        if not bool(torch.isfinite(xyz).all()):
            raise ValueError("xyz: expected finite coordinates at real points, got NaN or inf")
        if features is not None and not bool(torch.isfinite(features).all()):
            raise ValueError("features: expected finite values at real points, got NaN or inf")
        return xyz, features

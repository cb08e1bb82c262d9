"""Membrane displacements from flow and depth: track each mesh vertex in the image, lift to 3D.

For every mesh vertex seen by the camera: its reference pixel ``x`` (the vertex projected with
the pinhole), its tracked pixel ``x + flow(x)``, and the camera-frame points at both pixels from
the reference and the current depth (a robust median over a small window, so depth holes and
speckle do not matter). The displacement is the difference of the two lifted points, in the
mesh frame, so the mesh fit's residual cancels. Vertices without valid depth, or whose
displacement departs from their neighbours' median by more than a threshold, count as
unobserved; their displacements are filled by the zero-force extension of the membrane
model (`fill_unobserved`), and the rim is held fixed.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

from tactile import fields
from tactile.bubble.flow import bilinear
from tactile.reading import ReadingQuality

FILL_CACHE_SIZE = 64  # factorisations kept for distinct unobserved sets


@dataclass(frozen=True)
class LiftConfig:
    """Settings of the lifting.

    Attributes:
        window: px, half-width of the depth window sampled around a tracked pixel.
        min_valid: share of the window's pixels that must hold a valid depth.
        depth_range_m: (near, far) m, camera-frame depths accepted as membrane.
        border: px, vertices projecting closer than this to the image edge are unobserved.
        visible_tolerance_m: a vertex is seen in the reference when the reference depth at its
            pixel is within this of the vertex's own depth (the mesh fit holds there).
        max_displacement_m: larger displacements are rejected as outliers.
        neighbour_tolerance_m: a displacement this far from its mesh neighbours' median is an outlier.
        equilibrium_reference: the reference mesh is the inflation of a stress-free dome fitted to
            the reference depth (`tactile.bubble.mesh_fit.fit_equilibrium_mesh`), and the nonlinear
            membrane is pre-stressed from that dome at the reference's gauge pressure; else the
            fitted dome itself.
        ambient_pressure_pa: Pa, what an absolute pressure reading is measured against for
            ``equilibrium_reference`` (the gauge is the reference's pressure less this; 0 for a
            gauge sensor).
        rest_stiffness_n_per_m: N/m, E*t of the inflation that fits the stress-free dome; 0: not
            chosen yet (`tars calibrate` picks the one the reference depth fits best,
            `mesh_fit.preferred_rest_stiffness`, and records it).
        rest_poisson: the Poisson ratio of that inflation.
    """

    window: int = 3
    min_valid: float = 0.25
    depth_range_m: tuple[float, float] = (0.02, 0.2)
    border: int = 4
    visible_tolerance_m: float = 0.005
    max_displacement_m: float = 0.025
    neighbour_tolerance_m: float = 0.004
    equilibrium_reference: bool = False
    ambient_pressure_pa: float = 101325.0
    rest_stiffness_n_per_m: float = 0.0
    rest_poisson: float = 0.45

    def __post_init__(self):
        if not isinstance(self.equilibrium_reference, bool):
            raise ValueError(f"lift config: equilibrium_reference: expected true or false, got "
                             f"{self.equilibrium_reference!r}")
        fields.number("lift config", "ambient_pressure_pa", self.ambient_pressure_pa, 0.0, 2.0e5, "Pa")
        fields.number("lift config", "rest_stiffness_n_per_m", self.rest_stiffness_n_per_m, 0.0, 1.0e5, "N/m")
        fields.number("lift config", "rest_poisson", self.rest_poisson, 0.0, 0.5)
        # window and border index pixels: stored as ints (a file's 3.0 would fail as an index later)
        for name, high in (("window", 50), ("border", None)):
            object.__setattr__(self, name, fields.number("lift config", name, getattr(self, name), 0, high, "px",
                                                         integer=True))
        fields.number("lift config", "min_valid", self.min_valid, 0.0, 1.0, low_open=True)
        for name in ("visible_tolerance_m", "max_displacement_m", "neighbour_tolerance_m"):
            fields.number("lift config", name, getattr(self, name), 0.0, 1.0, "m", low_open=True)
        near, far = self.depth_range_m
        if not 0.0 < near < far:
            raise ValueError(f"lift config: depth_range_m must be 0 < near < far m, got {self.depth_range_m}")

    def reference_gauge_pa(self, reference_pressure_pa: float) -> float:
        """Pa: the gauge pressure of a reference whose absolute pressure is ``reference_pressure_pa``
        (less ``ambient_pressure_pa``), what inflates an equilibrium reference."""
        return float(reference_pressure_pa) - self.ambient_pressure_pa


def nan_median(values: np.ndarray, axis: int) -> np.ndarray:
    """``np.nanmedian(values, axis)`` to the bit (the mean of the two middle values of an even
    count), NaN where a slice holds no number, without its warning: one sort (NaN sorts last)
    and the valid count, about 10x faster than numpy's masked path on the front end's
    (390, 49) depth windows."""
    ordered = np.moveaxis(np.sort(values, axis=axis), axis, -1)
    count = np.count_nonzero(~np.isnan(ordered), axis=-1)
    last = ordered.shape[-1] - 1
    low = np.take_along_axis(ordered, np.maximum((count - 1) // 2, 0)[..., None], -1)[..., 0]
    high = np.take_along_axis(ordered, np.minimum(count // 2, last)[..., None], -1)[..., 0]
    median = (low + high) / 2
    median[count == 0] = np.nan
    return median


def window_depth(depth: np.ndarray, pixels: np.ndarray, config: LiftConfig) -> np.ndarray:
    """(P,) m: median of the valid depths in a window around each (x, y) pixel; NaN if too few.

    Args:
        depth: (H, W) m, 0 = no depth. pixels: (P, 2) float px.
    """
    h, w = depth.shape
    r = config.window
    offsets = np.arange(-r, r + 1)
    cols = np.clip(np.rint(pixels[:, 0]).astype(np.int64)[:, None] + offsets, 0, w - 1)  # (P, 2r+1)
    rows = np.clip(np.rint(pixels[:, 1]).astype(np.int64)[:, None] + offsets, 0, h - 1)
    samples = depth[rows[:, :, None], cols[:, None, :]].reshape(len(pixels), -1)  # (P, (2r+1)^2)
    near, far = config.depth_range_m
    valid = (samples > near) & (samples < far)
    median = nan_median(np.where(valid, samples, np.nan), axis=1)
    median[valid.mean(axis=1) < config.min_valid] = np.nan
    return median


def neighbour_lists(n_vertices: int, triangles: np.ndarray) -> np.ndarray:
    """(M, D) int: each vertex's mesh neighbours, padded with -1 (D the largest degree)."""
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    edges = np.unique(np.sort(np.concatenate([edges, edges[:, ::-1]]), axis=1), axis=0)
    edges = np.concatenate([edges, edges[:, ::-1]])
    order = np.argsort(edges[:, 0], kind="stable")
    edges = edges[order]
    counts = np.bincount(edges[:, 0], minlength=n_vertices)
    table = -np.ones((n_vertices, max(int(counts.max()), 1)), dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(len(edges)) - starts[edges[:, 0]]
    table[edges[:, 0], slot] = edges[:, 1]
    return table


@dataclass(frozen=True)
class Observation:
    """Raw per-vertex displacements of one frame, before filling.

    Attributes:
        displacements: (M, 3) float64, m, mesh frame; zero where not observed.
        observed: (M,) bool, vertices with a trusted measurement (never the rim).
        depth_valid: (M,) bool, vertices with a valid depth at their tracked pixel, or None.
        quality: the front end's `tactile.ReadingQuality` of the frame, or None when not assessed.
    """

    displacements: np.ndarray
    observed: np.ndarray
    depth_valid: np.ndarray | None = None
    quality: ReadingQuality | None = None


class VertexTracker:
    """Tracks the reference mesh's vertices through flow and depth (see the module docstring).

    Args:
        vertices: (M, 3) m, reference mesh in the mesh frame. triangles: (T, 3). rim: (R,).
        reference_depth: (H, W) m, contact-free depth (0 = none).
        ray_x, ray_y: (H, W) camera rays. pinhole: (4,) fx, fy, cx, cy px.
        mesh_from_camera: (4, 4) rigid transform.
        config: `LiftConfig`.
    """

    def __init__(self, vertices, triangles, rim, reference_depth, ray_x, ray_y, pinhole, mesh_from_camera,
                 config: LiftConfig = LiftConfig()):
        self.config = config
        self.rotation = np.asarray(mesh_from_camera, dtype=np.float64)[:3, :3]  # mesh_from_camera
        camera_from_mesh = np.linalg.inv(mesh_from_camera)
        camera = vertices @ camera_from_mesh[:3, :3].T + camera_from_mesh[:3, 3]  # (M, 3)
        fx, fy, cx, cy = pinhole
        h, w = reference_depth.shape
        z = camera[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            pixels = np.column_stack([fx * camera[:, 0] / z + cx, fy * camera[:, 1] / z + cy])
        inside = (z > 0) & np.all(np.isfinite(pixels), axis=1)
        inside &= (pixels[:, 0] >= config.border) & (pixels[:, 0] <= w - 1 - config.border)
        inside &= (pixels[:, 1] >= config.border) & (pixels[:, 1] <= h - 1 - config.border)
        pixels[~inside] = 0.0
        self.ray_x, self.ray_y = ray_x, ray_y
        self.pixels = pixels  # (M, 2) reference pixels
        reference_z = window_depth(reference_depth, pixels, config)
        self.reference_z = reference_z  # (M,) m, reference depth at each vertex's pixel (NaN: none)
        visible = inside & np.isfinite(reference_z) & (np.abs(reference_z - z) < config.visible_tolerance_m)
        visible[np.asarray(rim)] = False
        self.visible = visible  # (M,) bool
        self.reference_points = self._lift(pixels, np.nan_to_num(reference_z))  # (M, 3) camera frame
        self.neighbours = neighbour_lists(len(vertices), np.asarray(triangles))

    def _lift(self, pixels: np.ndarray, z: np.ndarray) -> np.ndarray:
        """(P, 3) m camera-frame points at sub-pixel positions with depths z (P,) m."""
        return np.column_stack([bilinear(self.ray_x, pixels) * z, bilinear(self.ray_y, pixels) * z, z])

    def observe(self, pixel_flow: np.ndarray, depth: np.ndarray) -> Observation:
        """Displacements of the visible vertices for one frame.

        Args:
            pixel_flow: (M, 2) px, full-resolution flow at each vertex's reference pixel.
            depth: (H, W) m, current depth (0 = none).
        """
        config = self.config
        tracked = self.pixels + pixel_flow
        z = window_depth(depth, tracked, config)
        h, w = depth.shape
        ok = self.visible & np.isfinite(z) & np.all(np.isfinite(tracked), axis=1)
        ok &= (tracked[:, 0] >= 0) & (tracked[:, 0] <= w - 1) & (tracked[:, 1] >= 0) & (tracked[:, 1] <= h - 1)
        moved = (self._lift(tracked, np.nan_to_num(z)) - self.reference_points) @ self.rotation.T  # (M, 3)
        ok &= np.linalg.norm(moved, axis=1) < config.max_displacement_m
        moved[~ok] = np.nan
        neighbour = np.where(self.neighbours[:, :, None] >= 0, moved[self.neighbours], np.nan)  # (M, D, 3)
        median = nan_median(neighbour, axis=1)  # (M, 3)
        deviation = np.linalg.norm(moved - median, axis=1)
        ok &= ~(deviation > config.neighbour_tolerance_m)  # NaN median (no neighbour) keeps the vertex
        moved[~ok] = 0.0
        return Observation(displacements=moved, observed=ok, depth_valid=self.visible & np.isfinite(z))


class ZeroForceFill:
    """Fills unobserved vertices so that they carry no contact force.

    Solves ``K_HH u_H = b_H - K_HO u_O`` with ``b = dp a n`` the air-pressure load, i.e. the
    hidden vertices are in equilibrium under the air pressure alone.

    The rim is held at zero. Factorisations are cached per unobserved set, which changes
    little from frame to frame.

    Args:
        stiffness: (3M, 3M) sparse stiffness of the membrane model (N/m, interleaved dofs).
        rim: (R,) int rim vertex indices.
    """

    def __init__(self, stiffness, rim):
        self.K = stiffness.tocsr()
        self.n = self.K.shape[0] // 3
        self.rim = np.zeros(self.n, dtype=bool)
        self.rim[np.asarray(rim)] = True
        self._cache: OrderedDict[bytes, tuple] = OrderedDict()

    def __call__(self, observation: Observation, load: np.ndarray | None = None) -> np.ndarray:
        """(M, 3) m: the observation's displacements with the unobserved vertices filled.

        Args:
            observation: the raw displacements.
            load: (M, 3) N, the air-pressure load ``dp a n`` (None: no pressure change).
        """
        hidden = ~observation.observed & ~self.rim
        filled = observation.displacements.copy()
        filled[self.rim] = 0.0
        if not hidden.any():
            return filled
        key = hidden.tobytes()
        entry = self._cache.get(key)
        if entry is None:
            hidden_dofs = (3 * np.flatnonzero(hidden)[:, None] + np.arange(3)).ravel()
            known_dofs = (3 * np.flatnonzero(~hidden)[:, None] + np.arange(3)).ravel()
            block = self.K[hidden_dofs][:, hidden_dofs].tocsc()
            entry = (hidden_dofs, known_dofs, spla.splu(block), self.K[hidden_dofs][:, known_dofs].tocsr())
            self._cache[key] = entry
            if len(self._cache) > FILL_CACHE_SIZE:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        hidden_dofs, known_dofs, lu, coupling = entry
        flat = filled.ravel()
        rhs = -(coupling @ flat[known_dofs])
        if load is not None:
            rhs += np.asarray(load, dtype=np.float64).ravel()[hidden_dofs]
        flat[hidden_dofs] = lu.solve(rhs)
        return flat.reshape(-1, 3)

"""The reference membrane mesh: the project's elliptic dome fitted to the reference depth.

The rim (plane, centre, semi-axes) comes from the sensor description; the dome's height and
bulge (see `fem.meshes.dome_height_profile`) are fitted by robust least squares to the
membrane surface seen by the internal camera in the contact-free reference frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from fem import elliptic_dome
from fem.meshes import dome_height_profile
from tactile.bubble.description import DOME_HEIGHT_RANGE_M, SensorDescription, SensorDescriptionError

FIT_POINTS = 6000  # surface points used by the fit (a deterministic subsample)
FIT_LOSS_SCALE = 1.0e-3  # m, soft-L1 scale: residuals beyond ~1 mm count as outliers
RIM_MARGIN = 0.97  # only points inside this normalised elliptic radius are fitted (no rim clamp)


@dataclass(frozen=True)
class DomeFit:
    """The dome fitted to the reference surface.

    Attributes:
        height: m, dome height above the rim plane. bulge: in (0, 1].
        rms_residual: m, root-mean-square height residual of the fitted points.
        median_residual: m, median absolute height residual.
        n_points: surface points used.
    """

    height: float
    bulge: float
    rms_residual: float
    median_residual: float
    n_points: int

    def to_dict(self) -> dict:
        return {"height_m": self.height, "bulge": self.bulge, "rms_residual_m": self.rms_residual,
                "median_residual_m": self.median_residual, "n_points": self.n_points}


def median_depth(depths) -> np.ndarray:
    """(H, W) m: per-pixel median of the valid (> 0) depths of several frames, 0 where none is valid."""
    stack = np.stack([np.asarray(d, dtype=np.float64) for d in depths])
    stack[stack <= 0] = np.nan
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            median = np.nanmedian(stack, axis=0)
    return np.nan_to_num(median, nan=0.0)


def surface_points(depth: np.ndarray, ray_x: np.ndarray, ray_y: np.ndarray,
                   mesh_from_camera: np.ndarray) -> np.ndarray:
    """(P, 3) m: the valid depth pixels as points in the mesh frame.

    Args:
        depth: (H, W) m, 0 = no depth. ray_x, ray_y: (H, W) camera rays.
        mesh_from_camera: (4, 4) rigid transform.
    """
    valid = depth > 0
    z = depth[valid]
    camera = np.column_stack([ray_x[valid] * z, ray_y[valid] * z, z])
    return camera @ mesh_from_camera[:3, :3].T + mesh_from_camera[:3, 3]


def _rho(points: np.ndarray, description: SensorDescription) -> np.ndarray:
    offset = (points[:, :2] - description.rim_centre) / description.rim_semi_axes
    return np.hypot(offset[:, 0], offset[:, 1])


def fit_dome(points: np.ndarray, description: SensorDescription) -> DomeFit:
    """Fit the dome's height and bulge to surface points (P, 3) m in the mesh frame.

    Raises:
        SensorDescriptionError: when too few points lie over the rim ellipse (the description's
            rim or camera transform does not fit the recording).
    """
    rho = _rho(points, description)
    above = points[:, 2] - description.rim_z
    inside = (rho < RIM_MARGIN) & (above > -0.01)
    if inside.sum() < 100:
        raise SensorDescriptionError(
            f"{description.source}: only {int(inside.sum())} reference depth points lie over the described rim; "
            f"does camera.depth_unit_m ({description.depth_unit_m:g} m), camera.camera_from_mesh or the rim fit this "
            "recording?")
    chosen = np.flatnonzero(inside)
    if len(chosen) > FIT_POINTS:
        chosen = chosen[np.linspace(0, len(chosen) - 1, FIT_POINTS).astype(np.int64)]
    rho, above = rho[chosen], above[chosen]

    def residual(theta):
        return dome_height_profile(rho, theta[0], theta[1]) - above

    low, high = DOME_HEIGHT_RANGE_M
    start = [min(max(description.mesh["height"], low), high), min(max(description.mesh["bulge"], 0.05), 0.99)]
    result = least_squares(residual, start, bounds=([low, 0.01], [high, 1.0]), loss="soft_l1",
                           f_scale=FIT_LOSS_SCALE)
    final = residual(result.x)
    return DomeFit(height=float(result.x[0]), bulge=float(result.x[1]),
                   rms_residual=float(np.sqrt(np.mean(final**2))),
                   median_residual=float(np.median(np.abs(final))), n_points=len(chosen))


def dome_mesh(description: SensorDescription, height: float, bulge: float):
    """``(vertices (M, 3) m, triangles (T, 3), rim (R,))``: the elliptic dome of the description.

    Raises:
        SensorDescriptionError: when the description lists rim indices other than the dome's.
    """
    vertices, triangles, rim = elliptic_dome(
        n_vertices=description.mesh["n_vertices"], semi_axes=tuple(description.rim_semi_axes),
        height=height, bulge=bulge, rim_z=description.rim_z, centre=tuple(description.rim_centre))
    if description.rim_indices is not None and not np.array_equal(np.sort(description.rim_indices), np.sort(rim)):
        raise SensorDescriptionError(f"{description.source}: rim.indices differ from the rim of the "
                                     f"{description.mesh['n_vertices']}-vertex elliptic dome")
    return vertices, triangles, rim


def fit_reference_mesh(description: SensorDescription, reference_depth: np.ndarray, ray_x: np.ndarray,
                       ray_y: np.ndarray):
    """The reference mesh fitted to a reference depth image.

    Args:
        description: the sensor description (rim, camera transform, mesh settings).
        reference_depth: (H, W) m, contact-free depth (0 = no depth), e.g. `median_depth`.
        ray_x, ray_y: (H, W) camera rays.
    Returns:
        ``(vertices (M, 3) m, triangles (T, 3), rim (R,), fit: DomeFit)``.
    """
    points = surface_points(reference_depth, ray_x, ray_y, description.mesh_from_camera)
    fit = fit_dome(points, description)
    vertices, triangles, rim = dome_mesh(description, fit.height, fit.bulge)
    return vertices, triangles, rim, fit

"""The reference membrane mesh: the project's elliptic dome fitted to the reference depth.

The rim (plane, centre, semi-axes) comes from the sensor description; the dome's height and
bulge (see `fem.meshes.dome_height_profile`) are fitted by robust least squares to the
membrane surface seen by the internal camera in the contact-free reference frames.

An inflated membrane is no elliptic dome: on the simulated bubble the fitted dome is 0.76 mm RMS
from the true reference surface (`bench/bubble_reference_mesh.py`), and no membrane is in
equilibrium in it. `fit_equilibrium_mesh` fits the *stress-free* dome instead: its height and
bulge chosen so that its inflation at the reference gauge pressure (`fem.nonlinear`, at a given
E*t and Poisson ratio) matches the reference depth; the reference mesh is then that inflation,
an exact equilibrium, and the stress-free dome its rest shape. On the simulated bubble, at 780
and 950 N/m, it finds a dome 0.16 and 0.15 mm RMS from the simulator's stress-free mesh and an
inflation 0.15 and 0.17 mm from the true surface (`bench/bubble_reference_mesh.py`). The fit
searches a grid of domes before least squares refines the best: the depth misfit is not smooth in
the dome, and from a single start the choice of E*t below moved with a 2 Pa change of the
gauge on the real press (`bench/bubble_rest_dome_scan.py`).
`preferred_rest_stiffness` picks the E*t at which such an inflation fits the depth best: the
reference shape measures E*t against the pressure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from fem import elliptic_dome
from fem.meshes import dome_height_profile
from fem.nonlinear import NonlinearMembrane, solve_equilibrium
from tactile.bubble.description import DOME_HEIGHT_RANGE_M, SensorDescription, SensorDescriptionError

FIT_POINTS = 6000  # surface points used by the fit (a deterministic subsample)
FIT_LOSS_SCALE = 1.0e-3  # m, soft-L1 scale: residuals beyond ~1 mm count as outliers
RIM_MARGIN = 0.97  # only points inside this normalised elliptic radius are fitted (no rim clamp)
INFLATION_RHO = 0.9  # an inflated mesh is fitted inside this normalised elliptic radius (the wall beyond is steep)
INFLATION_NEIGHBOURS = 12  # depth points averaged against each inflated vertex
INFLATION_REACH_M = 0.004  # m: a vertex whose nearest depth points lie farther than this in x-y is not fitted
REST_BULGE_GRID = (0.1, 0.3, 0.5, 0.7, 0.9)  # the stress-free dome's bulges of the first, coarse search
REST_HEIGHT_SHARES = np.linspace(0.45, 1.0, 12)  # its heights there, shares of the depth-fitted dome's
REST_FIT_STEP = 1e-2  # relative difference step of the least-squares refinement
REST_STIFFNESS_GRID = (400.0, 550.0, 700.0, 850.0, 950.0, 1100.0, 1300.0, 1600.0, 2000.0, 3000.0)  # N/m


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


@dataclass(frozen=True)
class RestDomeFit:
    """The stress-free dome fitted through its inflation (`fit_equilibrium_mesh`).

    Attributes:
        height: m, the stress-free dome's height. bulge: its bulge.
        stiffness: E * t, N/m, and poisson: the membrane the inflation was computed with.
        gauge: Pa, the inflating gauge pressure.
        depth_rms: m, RMS height residual of the inflated mesh against the reference depth.
    """

    height: float
    bulge: float
    stiffness: float
    poisson: float
    gauge: float
    depth_rms: float


def surface_height_residual(vertices: np.ndarray, interior: np.ndarray, points: np.ndarray, tree,
                            description: SensorDescription) -> np.ndarray:
    """(M,) m: each vertex's height above the mean of its ``INFLATION_NEIGHBOURS`` nearest surface
    points in x-y; 0 at the vertices not compared (the rim, beyond ``INFLATION_RHO``, or farther
    than ``INFLATION_REACH_M`` from the points). ``tree``: a ``scipy.spatial.cKDTree`` of
    ``points[:, :2]``; ``interior`` (M,) bool."""
    distances, nearest = tree.query(vertices[:, :2], k=INFLATION_NEIGHBOURS)
    used = interior & (_rho(vertices, description) < INFLATION_RHO) & (distances.max(axis=1) < INFLATION_REACH_M)
    return np.where(used, vertices[:, 2] - points[nearest, 2].mean(axis=1), 0.0)


def fit_equilibrium_mesh(description: SensorDescription, points: np.ndarray, start: DomeFit, gauge: float,
                         stiffness: float, poisson: float):
    """The stress-free dome whose inflation matches the reference surface, and that inflation.

    The misfit is `surface_height_residual`'s RMS. The domes of ``REST_BULGE_GRID`` x
    ``REST_HEIGHT_SHARES`` (of the depth-fitted dome's height) are inflated first, 60 Newton
    solves, then least squares refines the best.

    Args:
        description: the sensor description. points: (P, 3) m, reference surface points (mesh
            frame, `surface_points`). start: the dome fitted to them (`fit_dome`), whose height
            scales the grid.
        gauge: Pa, the reference's gauge pressure (> 0). stiffness: E * t, N/m. poisson: nu.
    Returns:
        ``(reference (M, 3) m: the inflation, rest (M, 3) m: the stress-free dome, triangles (T, 3),
        rim (R,), RestDomeFit)``.
    Raises:
        ValueError: on a gauge that does not inflate (<= 0 Pa).
    """
    from scipy.spatial import cKDTree

    if not gauge > 0:
        raise ValueError(f"gauge: an equilibrium reference needs the bubble inflated, a gauge pressure > 0 Pa; got "
                         f"{gauge!r} (is the ambient pressure above the reference's?)")
    _, triangles, rim = dome_mesh(description, start.height, start.bulge)
    interior = np.ones(description.mesh["n_vertices"], dtype=bool)
    interior[rim] = False
    free = np.flatnonzero(np.repeat(interior, 3))
    tree = cKDTree(points[:, :2])
    warm = {"displacements": None}

    def inflate(theta):
        rest = dome_mesh(description, theta[0], theta[1])[0]
        membrane = NonlinearMembrane.build(rest, triangles, rim, stiffness, poisson)
        solved = solve_equilibrium(membrane, np.zeros_like(rest), gauge, free, initial=warm["displacements"])
        if not solved.converged:  # a warm start from a distant trial can fail where a cold one does not
            solved = solve_equilibrium(membrane, np.zeros_like(rest), gauge, free)
        warm["displacements"] = solved.displacements
        return rest, rest + solved.displacements

    def residual(theta):
        return surface_height_residual(inflate(theta)[1], interior, points, tree, description)

    def misfit(theta) -> float:
        final = residual(theta)
        return float(np.sqrt(np.mean(final[final != 0.0] ** 2))) if np.any(final != 0.0) else np.inf

    # The misfit is not smooth in the dome (vertices enter and leave the comparison, neighbour sets
    # change), and from one start least squares stops in whichever dip it meets first: a grid of
    # domes first, then least squares from the best, with difference steps wider than the dips.
    low, high = DOME_HEIGHT_RANGE_M
    grid = [(height, bulge) for bulge in REST_BULGE_GRID
            for height in np.clip(start.height * REST_HEIGHT_SHARES, low, high)]
    guess = min(grid, key=misfit)
    result = least_squares(residual, guess, bounds=([low, 0.01], [high, 1.0]), diff_step=REST_FIT_STEP)
    rest, reference = inflate(result.x)
    depth_rms = misfit(result.x)
    depth_rms = depth_rms if np.isfinite(depth_rms) else float("nan")  # no vertex over the depth points
    fit = RestDomeFit(height=float(result.x[0]), bulge=float(result.x[1]), stiffness=float(stiffness),
                      poisson=float(poisson), gauge=float(gauge), depth_rms=depth_rms)
    return reference, rest, triangles, rim, fit


def preferred_rest_stiffness(description: SensorDescription, points: np.ndarray, start: DomeFit, gauge: float,
                             poisson: float, grid=REST_STIFFNESS_GRID) -> tuple[float, dict]:
    """E*t N/m of ``grid`` whose equilibrium mesh (`fit_equilibrium_mesh`) fits the reference surface
    ``points`` best, and ``{E*t: depth RMS m}`` of every value tried."""
    misfits = {float(e): fit_equilibrium_mesh(description, points, start, gauge, e, poisson)[4].depth_rms for e in grid}
    return min(misfits, key=misfits.get), misfits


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
    _, fit = reference_surface(description, reference_depth, ray_x, ray_y)
    vertices, triangles, rim = dome_mesh(description, fit.height, fit.bulge)
    return vertices, triangles, rim, fit


def reference_surface(description: SensorDescription, reference_depth: np.ndarray, ray_x: np.ndarray,
                      ray_y: np.ndarray) -> tuple[np.ndarray, DomeFit]:
    """``(points (P, 3) m, DomeFit)``: a reference depth's surface points in the mesh frame
    (`surface_points`) and the dome fitted to them (`fit_dome`); arguments as `fit_reference_mesh`'s."""
    points = surface_points(reference_depth, ray_x, ray_y, description.mesh_from_camera)
    return points, fit_dome(points, description)

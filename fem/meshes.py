"""Mesh generators: an elliptic bubble dome like a real soft-bubble sensor, and a closed sphere.

Each returns ``(vertices (M, 3) float64 m, triangles (T, 3) int, rim (R,) int)`` with the
triangles wound so that their normals point out of the bubble.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import Delaunay

GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))  # rad, the sunflower spiral's angular step
MAX_DOME_VERTICES = 100_000  # a 10,000-vertex dome assembles in 0.08 s; 1e9 would take gigabytes
MAX_SUBDIVISIONS = 7  # 163,842 sphere vertices


def dome_height_profile(rho: np.ndarray, height: float, bulge: float) -> np.ndarray:
    """Height above the rim plane, m, of a point at normalised elliptic radius ``rho`` in [0, 1].

    An ellipsoid cap: ``bulge`` -> 0 tends to a paraboloid, ``bulge`` = 1 is a half
    ellipsoid whose wall meets the rim vertically. Zero on the rim, ``height`` at the top.
    """
    top = 1.0 - np.sqrt(1.0 - bulge)
    return height * (np.sqrt(1.0 - bulge * rho**2) - np.sqrt(1.0 - bulge)) / top


def elliptic_dome(n_vertices: int = 390, semi_axes: tuple[float, float] = (0.0575, 0.040),
                  height: float = 0.040, bulge: float = 0.75, rim_z: float = 0.0,
                  centre: tuple[float, float] = (0.0, 0.0)):
    """A bubble dome over an elliptic rim, with exactly ``n_vertices`` vertices.

    Interior points follow a sunflower spiral (near-uniform spacing), the rim is a ring of
    about ``2 sqrt(pi n)`` points, and the triangulation is the Delaunay triangulation of
    the points projected on the rim plane.

    Args:
        n_vertices: total number of vertices, in [20, MAX_DOME_VERTICES].
        semi_axes: (a, b) m, rim ellipse semi-axes along x and y (default 115 x 80 mm rim).
        height: m, dome height above the rim plane.
        bulge: in (0, 1], shape of the cap (see `dome_height_profile`).
        rim_z: m, height of the rim plane.
        centre: (x, y) m, centre of the rim ellipse.
    """
    if isinstance(n_vertices, bool) or not isinstance(n_vertices, (int, np.integer)) or not (
            20 <= n_vertices <= MAX_DOME_VERTICES):
        raise ValueError(f"n_vertices: expected an integer in [20, {MAX_DOME_VERTICES}], got {n_vertices!r}")
    if not 0.0 < bulge <= 1.0:
        raise ValueError(f"bulge: expected a value in (0, 1], got {bulge}")
    for name, value, positive in (("semi_axes", semi_axes, True), ("centre", centre, False)):
        values = np.asarray(value, dtype=np.float64)
        if values.shape != (2,) or not np.all(np.isfinite(values)) or (positive and np.any(values <= 0)):
            kind = "finite positive" if positive else "finite"
            raise ValueError(f"{name}: expected two {kind} numbers in m, got {value!r}")
    if not (np.isfinite(height) and height > 0) or not np.isfinite(rim_z):
        raise ValueError(f"height, rim_z: expected a finite height > 0 m and a finite rim_z, got {height!r}, {rim_z!r}")
    a, b = semi_axes
    n_rim = int(round(2.0 * np.sqrt(np.pi * n_vertices) * 1.0))
    n_inner = n_vertices - n_rim
    k = np.arange(n_inner)
    # Keep the spiral a half spacing away from the rim so no sliver forms next to it.
    rho_inner = np.sqrt((k + 0.5) / n_inner) * (1.0 - 0.5 / np.sqrt(n_inner))
    theta_inner = k * GOLDEN_ANGLE
    theta_rim = 2.0 * np.pi * np.arange(n_rim) / n_rim
    rho = np.concatenate([rho_inner, np.ones(n_rim)])
    theta = np.concatenate([theta_inner, theta_rim])
    x = centre[0] + a * rho * np.cos(theta)
    y = centre[1] + b * rho * np.sin(theta)
    z = rim_z + dome_height_profile(rho, height, bulge)
    vertices = np.column_stack([x, y, z])
    triangles = Delaunay(np.column_stack([x, y])).simplices.astype(np.int64)
    triangles = _wind_outward_from(triangles, vertices, direction=np.array([0.0, 0.0, 1.0]))
    rim = np.arange(n_inner, n_vertices)
    return vertices, triangles, rim


def icosphere(radius: float = 0.05, subdivisions: int = 4):
    """A closed sphere: an icosahedron split ``subdivisions`` times, vertices on the sphere.

    Has ``10 * 4**subdivisions + 2`` vertices (2562 for 4) and no rim.
    """
    if isinstance(subdivisions, bool) or not isinstance(subdivisions, (int, np.integer)) or not (
            0 <= subdivisions <= MAX_SUBDIVISIONS):
        raise ValueError(f"subdivisions: expected an integer in [0, {MAX_SUBDIVISIONS}], got {subdivisions!r}")
    phi = (1.0 + np.sqrt(5.0)) / 2.0
    vertices = np.array(
        [[-1, phi, 0], [1, phi, 0], [-1, -phi, 0], [1, -phi, 0],
         [0, -1, phi], [0, 1, phi], [0, -1, -phi], [0, 1, -phi],
         [phi, 0, -1], [phi, 0, 1], [-phi, 0, -1], [-phi, 0, 1]], dtype=float)
    triangles = np.array(
        [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
         [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
         [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
         [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], dtype=np.int64)
    for _ in range(subdivisions):
        vertices, triangles = _split_triangles(vertices, triangles)
    vertices = radius * vertices / np.linalg.norm(vertices, axis=1, keepdims=True)
    crosses = np.cross(vertices[triangles[:, 1]] - vertices[triangles[:, 0]],
                       vertices[triangles[:, 2]] - vertices[triangles[:, 0]])
    inward = np.einsum("ij,ij->i", crosses, vertices[triangles].mean(axis=1)) < 0
    triangles[inward] = triangles[inward][:, ::-1]
    return vertices, triangles, np.zeros(0, dtype=np.int64)


def _split_triangles(vertices: np.ndarray, triangles: np.ndarray):
    """Split every triangle into four through its edge midpoints (shared midpoints merged)."""
    edges = np.sort(triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    unique_edges, edge_of = np.unique(edges, axis=0, return_inverse=True)
    midpoints = 0.5 * (vertices[unique_edges[:, 0]] + vertices[unique_edges[:, 1]])
    mid = (len(vertices) + edge_of.reshape(-1, 3))  # (T, 3): midpoints of edges 01, 12, 20
    a, b, c = triangles.T
    ab, bc, ca = mid.T
    new = np.concatenate([
        np.column_stack([a, ab, ca]), np.column_stack([ab, b, bc]),
        np.column_stack([ca, bc, c]), np.column_stack([ab, bc, ca])])
    return np.vstack([vertices, midpoints]), new


def _wind_outward_from(triangles: np.ndarray, vertices: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Flip the triangles whose normal has a negative component along ``direction``."""
    crosses = np.cross(vertices[triangles[:, 1]] - vertices[triangles[:, 0]],
                       vertices[triangles[:, 2]] - vertices[triangles[:, 0]])
    flipped = crosses @ direction < 0
    triangles = triangles.copy()
    triangles[flipped] = triangles[flipped][:, ::-1]
    return triangles

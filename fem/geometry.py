"""Pure geometry of a triangulated membrane: areas, normals, local frames, rim.

All functions take ``vertices: (M, 3) float64, m`` and ``triangles: (T, 3) int`` and are
vectorised over triangles.
"""

from __future__ import annotations

import numpy as np


def triangle_crosses(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(T, 3) m^2: ``(p1 - p0) x (p2 - p0)``, twice the area times the unit normal."""
    p0, p1, p2 = (vertices[triangles[:, k]] for k in range(3))
    return np.cross(p1 - p0, p2 - p0)


def triangle_areas(crosses: np.ndarray) -> np.ndarray:
    """(T,) m^2 from the (T, 3) crosses."""
    return 0.5 * np.linalg.norm(crosses, axis=1)


def vertex_areas(n_vertices: int, triangles: np.ndarray, areas: np.ndarray) -> np.ndarray:
    """(M,) m^2, lumped area: one third of the area of every adjacent triangle."""
    return np.bincount(triangles.ravel(), weights=np.repeat(areas / 3.0, 3), minlength=n_vertices)


def vertex_normals(n_vertices: int, triangles: np.ndarray, crosses: np.ndarray) -> np.ndarray:
    """(M, 3) unit vectors: the area-weighted mean of the adjacent triangle normals.

    The orientation follows the triangles' winding; `outward_sign` tells whether it points
    out of the bubble.
    """
    corners = triangles.ravel()
    summed = np.stack(
        [np.bincount(corners, weights=np.repeat(crosses[:, c], 3), minlength=n_vertices) for c in range(3)],
        axis=1,
    )
    norms = np.linalg.norm(summed, axis=1, keepdims=True)
    return summed / np.where(norms > 0, norms, 1.0)


def local_frames(vertices: np.ndarray, triangles: np.ndarray, crosses: np.ndarray) -> np.ndarray:
    """(T, 3, 3) per-triangle orthonormal frames; rows are i, j (in the plane) and k (normal).

    ``i`` runs along the first edge (p0 -> p1), ``k`` along the triangle normal, ``j = k x i``.
    """
    edge = vertices[triangles[:, 1]] - vertices[triangles[:, 0]]
    i = edge / np.linalg.norm(edge, axis=1, keepdims=True)
    k = crosses / np.linalg.norm(crosses, axis=1, keepdims=True)
    j = np.cross(k, i)
    return np.stack([i, j, k], axis=1)


def edges_with_counts(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undirected edges ``(E, 2)`` (sorted pairs) and how many triangles share each ``(E,)``."""
    directed = triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    undirected = np.sort(directed, axis=1)
    return np.unique(undirected, axis=0, return_counts=True)


def open_edge_vertices(triangles: np.ndarray) -> np.ndarray:
    """Sorted indices of the vertices on edges used by exactly one triangle (the rim)."""
    edges, counts = edges_with_counts(triangles)
    return np.unique(edges[counts == 1])


def outward_sign(vertices: np.ndarray, triangles: np.ndarray, rim: np.ndarray) -> float:
    """+1 when the winding's normals point out of the bubble, -1 when they point in.

    The signed volume of the cones from a reference point to every triangle is positive for
    outward normals. The reference point is the rim's centroid for an open bubble (its cap
    then adds no volume when the rim is planar) or the vertex centroid for a closed one.
    """
    centre = vertices[rim].mean(axis=0) if len(rim) else vertices.mean(axis=0)
    p0, p1, p2 = (vertices[triangles[:, k]] - centre for k in range(3))
    signed_volume = np.einsum("ij,ij->", p0, np.cross(p1, p2)) / 6.0
    return 1.0 if signed_volume >= 0 else -1.0


def lowered_dome(vertices: np.ndarray, rim: np.ndarray, height_ratio: float) -> np.ndarray:
    """(M, 3) m: the dome ``vertices`` with every vertex's height above the rim's plane scaled by
    ``height_ratio``, the rim and each vertex's foot on that plane kept.

    A one-parameter family of stress-free shapes for an inflated membrane whose own rest shape
    is not measured: the lower dome it was stretched from (1 gives the dome itself). The rim's
    plane is its least-squares plane (through the rim centroid, normal to the rim's smallest
    principal direction, oriented towards the dome's apex).
    """
    rim_points = vertices[rim]
    centre = rim_points.mean(axis=0)
    normal = np.linalg.svd(rim_points - centre, full_matrices=False)[2][-1]
    height = (vertices - centre) @ normal
    if np.sum(height) < 0:
        normal, height = -normal, -height
    return vertices - ((1.0 - height_ratio) * height)[:, None] * normal

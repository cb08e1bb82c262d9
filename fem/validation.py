"""The single validation point for membrane meshes and estimator inputs.

Every check raises ``ValueError`` naming the argument, what was expected and what came in.
"""

from __future__ import annotations

import numbers

import numpy as np

from fem import geometry

# A triangle whose doubled area is below this fraction of its longest edge squared is degenerate.
DEGENERATE_RATIO = 1e-10
# Pa: the largest pressure change a soft bubble can see. Latex bubbles run at a few kPa of gauge
# pressure and a press changes it by a few hundred Pa; an absolute pressure (about 1e5 Pa) passed
# where the change is wanted lies far beyond.
MAX_PRESSURE_CHANGE = 2.0e4


def finite_array(name: str, value, shape: tuple, unit: str) -> np.ndarray:
    """A float64 copy of ``value`` with ``shape`` (``None`` = any length), finite everywhere."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name}: expected a numeric array of shape {_shape_text(shape)} in {unit}, "
                         f"got {type(value).__name__}") from error
    if array.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, array.shape)):
        raise ValueError(f"{name}: expected shape {_shape_text(shape)} in {unit}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: expected finite values in {unit}, got NaN or inf")
    return array


def finite_scalar(name: str, value, unit: str, minimum: float | None = None,
                  maximum: float | None = None, strict_minimum: bool = False) -> float:
    """``value`` as a finite float within the given bounds."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name}: expected a real number in {unit}, got {value!r}")
    number = float(value)
    if not np.isfinite(number):
        raise ValueError(f"{name}: expected a finite number in {unit}, got {number}")
    if minimum is not None and (number <= minimum if strict_minimum else number < minimum):
        relation = ">" if strict_minimum else ">="
        raise ValueError(f"{name}: expected {relation} {minimum} {unit}, got {number}")
    if maximum is not None and number > maximum:
        raise ValueError(f"{name}: expected <= {maximum} {unit}, got {number}")
    return number


def pressure_change(name: str, value) -> float:
    """``value`` as a finite pressure change in Pa within +-`MAX_PRESSURE_CHANGE`.

    The bound tells a change (current minus reference air pressure) from an absolute pressure
    (about 1e5 Pa), which would otherwise give forces of hundreds of newtons."""
    number = finite_scalar(name, value, "Pa (current minus reference air pressure)")
    if abs(number) > MAX_PRESSURE_CHANGE:
        raise ValueError(f"{name}: {number:.6g} Pa is not a pressure change (expected |{name}| <= "
                         f"{MAX_PRESSURE_CHANGE:g} Pa, the current minus the reference air pressure); "
                         "an absolute pressure was given where its change from the reference is wanted?")
    return number


def membrane_mesh(vertices, triangles, boundary):
    """Check a membrane mesh; returns ``(vertices (M,3) float64, triangles (T,3) int64, rim (R,) int64)``.

    Rejects wrong shapes, NaN/inf, out-of-range, repeated or duplicated triangles, degenerate
    triangles, edges shared by more than two triangles, inconsistent winding, vertices that
    belong to no triangle and out-of-range or repeated rim indices. ``boundary=None``
    takes the vertices of the mesh's open edges.
    """
    vertices = finite_array("vertices", vertices, (None, 3), "m")
    n_vertices = len(vertices)
    triangles = _index_array("triangles", triangles, (None, 3), n_vertices)
    if len(triangles) == 0:
        raise ValueError("triangles: expected at least one triangle, got none")
    repeated = (triangles[:, 0] == triangles[:, 1]) | (triangles[:, 1] == triangles[:, 2]) | (
        triangles[:, 0] == triangles[:, 2])
    if repeated.any():
        raise ValueError(f"triangles: triangle {int(np.argmax(repeated))} repeats a vertex")
    _, first, counts = np.unique(np.sort(triangles, axis=1), axis=0, return_index=True, return_counts=True)
    if (counts > 1).any():
        raise ValueError(f"triangles: triangle {int(first[np.argmax(counts > 1)])} is duplicated")
    crosses = geometry.triangle_crosses(vertices, triangles)
    p = vertices[triangles]
    longest_squared = np.max(np.sum((p - np.roll(p, 1, axis=1)) ** 2, axis=2), axis=1)
    degenerate = np.linalg.norm(crosses, axis=1) <= DEGENERATE_RATIO * longest_squared
    if degenerate.any():
        raise ValueError(f"triangles: triangle {int(np.argmax(degenerate))} is degenerate (zero area)")
    edges, edge_counts = geometry.edges_with_counts(triangles)
    if (edge_counts > 2).any():
        raise ValueError(f"triangles: edge {edges[np.argmax(edge_counts > 2)].tolist()} is shared by more "
                         "than two triangles (non-manifold mesh)")
    directed = triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    if len(np.unique(directed, axis=0)) < len(directed):
        raise ValueError("triangles: inconsistent winding (two triangles traverse an edge in the same "
                         "direction); orient all triangles the same way")
    used = np.zeros(n_vertices, dtype=bool)
    used[triangles.ravel()] = True
    if not used.all():
        raise ValueError(f"vertices: vertex {int(np.argmin(used))} belongs to no triangle")
    if boundary is None:
        rim = geometry.open_edge_vertices(triangles)
    else:
        rim = _index_array("boundary", boundary, (None,), n_vertices)
        if len(np.unique(rim)) < len(rim):
            raise ValueError("boundary: rim vertex indices must not repeat")
        rim = np.sort(rim)
    return vertices, triangles, rim


def _index_array(name: str, value, shape: tuple, n_vertices: int) -> np.ndarray:
    array = np.asarray(value)
    if array.size == 0 and len(shape) == 1:
        return np.zeros(0, dtype=np.int64)
    if array.dtype.kind not in "iu":
        if array.dtype.kind == "f" and np.all(np.isfinite(array)) and np.all(array == np.round(array)):
            array = array.astype(np.int64)
        else:
            raise ValueError(f"{name}: expected integer vertex indices, got dtype {array.dtype}")
    if array.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, array.shape)):
        raise ValueError(f"{name}: expected shape {_shape_text(shape)}, got {array.shape}")
    if array.size and (array.min() < 0 or array.max() >= n_vertices):
        raise ValueError(f"{name}: vertex indices must lie in [0, {n_vertices}), got range "
                         f"[{array.min()}, {array.max()}]")
    return array.astype(np.int64)


def _shape_text(shape: tuple) -> str:
    return "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"

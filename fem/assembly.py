"""Standard assembly of per-triangle 9 x 9 blocks into the global sparse stiffness."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from fem import element, geometry


def element_dofs(triangles: np.ndarray) -> np.ndarray:
    """(T, 9) int: global dof indices ``3 v + c`` of each triangle, nodes then components."""
    return (3 * triangles[:, :, None] + np.arange(3)).reshape(len(triangles), 9)


def assemble(element_matrices: np.ndarray, triangles: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """Sum (T, 9, 9) element blocks into a (3M, 3M) CSR matrix (COO -> CSR once)."""
    dofs = element_dofs(triangles)
    rows = np.repeat(dofs, 9, axis=1).ravel()
    cols = np.tile(dofs, (1, 9)).ravel()
    n = 3 * n_vertices
    matrix = sp.csr_matrix((element_matrices.ravel(), (rows, cols)), shape=(n, n))
    matrix.sum_duplicates()
    return matrix


def membrane_stiffness(vertices: np.ndarray, triangles: np.ndarray, stiffness: float,
                       poisson: float) -> sp.csr_matrix:
    """(3M, 3M) N/m: the assembled membrane stiffness of a (validated) mesh.

    Independent of the winding: flipping a triangle's normal flips its j axis, which only
    changes the sign of the shear strain and leaves the energy unchanged.
    """
    crosses = geometry.triangle_crosses(vertices, triangles)
    areas = geometry.triangle_areas(crosses)
    frames = geometry.local_frames(vertices, triangles, crosses)
    strain = element.strain_displacement(vertices, triangles, frames, areas)
    return assemble(element.element_stiffness(strain, areas, stiffness, poisson), triangles, len(vertices))

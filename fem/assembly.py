"""Standard assembly of per-triangle 9 x 9 blocks into the global sparse stiffness."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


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

"""Standard assembly of per-triangle 9 x 9 blocks into the global sparse stiffness."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from fem import element, geometry


def element_dofs(triangles: np.ndarray) -> np.ndarray:
    """(T, 9) int: global dof indices ``3 v + c`` of each triangle, nodes then components."""
    return (3 * triangles[:, :, None] + np.arange(3)).reshape(len(triangles), 9)


@dataclass(frozen=True, eq=False)
class AssemblyPattern:
    """Where every entry of a mesh's (T, 9, 9) element blocks lands in the summed CSR matrix.

    Found once per mesh (`assembly_pattern`); each assembly is then one weighted bincount into
    the matrix's data, without COO -> CSR's sort and duplicate sum.

    Attributes:
        indptr: (3M + 1,) int, indices: (nnz,) int: the summed matrix's CSR structure, columns
            sorted within each row.
        slots: (T * 81,) int, the data position of each block entry, in ``element_matrices.ravel()``
            order.
        size: 3M.
    """

    indptr: np.ndarray
    indices: np.ndarray
    slots: np.ndarray
    size: int

    def assemble(self, element_matrices: np.ndarray) -> sp.csr_matrix:
        """(3M, 3M) CSR: the sum of (T, 9, 9) element blocks in this pattern's mesh."""
        data = np.bincount(self.slots, weights=element_matrices.ravel(), minlength=len(self.indices))
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.size, self.size))


def assembly_pattern(triangles: np.ndarray, n_vertices: int) -> AssemblyPattern:
    """The `AssemblyPattern` of a (T, 3) triangle array on ``n_vertices`` vertices, cached per mesh."""
    triangles = np.ascontiguousarray(triangles, dtype=np.int64)
    return _pattern(triangles.tobytes(), len(triangles), int(n_vertices))


@lru_cache(maxsize=16)
def _pattern(triangle_bytes: bytes, n_triangles: int, n_vertices: int) -> AssemblyPattern:
    triangles = np.frombuffer(triangle_bytes, dtype=np.int64).reshape(n_triangles, 3)
    dofs = element_dofs(triangles)
    n = 3 * n_vertices
    rows = np.repeat(dofs, 9, axis=1).ravel()
    cols = np.tile(dofs, (1, 9)).ravel()
    keys, slots = np.unique(rows * n + cols, return_inverse=True)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(keys // n, minlength=n))])
    pattern = AssemblyPattern(indptr, keys % n, slots.ravel(), n)
    for array in (pattern.indptr, pattern.indices, pattern.slots):
        array.flags.writeable = False
    return pattern


def assemble(element_matrices: np.ndarray, triangles: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """Sum (T, 9, 9) element blocks into a (3M, 3M) CSR matrix (through the mesh's cached pattern)."""
    return assembly_pattern(triangles, n_vertices).assemble(element_matrices)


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

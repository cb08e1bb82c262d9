"""The constant-strain plane-stress membrane triangle, vectorised over all triangles.

Each triangle's 3D nodal displacements are projected onto its own plane (local axes i, j),
the constant in-plane strain follows from the linear shape functions, the plane-stress
law gives the stress, and the nodal forces are mapped back to 3D. Out-of-plane motion
of a single flat element carries no energy (zero bending stiffness).
"""

from __future__ import annotations

import numpy as np


def plane_stress_matrix(stiffness: float, poisson: float) -> np.ndarray:
    """(3, 3) N/m: the plane-stress law times thickness, ``[Nxx, Nyy, Nxy] = D [exx, eyy, gxy]``.

    Args:
        stiffness: E * t, N/m.
        poisson: nu, dimensionless.
    """
    nu = poisson
    return stiffness / (1.0 - nu * nu) * np.array(
        [[1.0, nu, 0.0], [nu, 1.0, 0.0], [0.0, 0.0, 0.5 * (1.0 - nu)]]
    )


def shape_function_gradients(vertices: np.ndarray, triangles: np.ndarray, normals: np.ndarray,
                             areas: np.ndarray) -> np.ndarray:
    """(T, 3, 3) 1/m: the 3D gradient of each triangle's three linear shape functions.

    Node a's gradient is ``k x e_a / (2 A)``, ``e_a`` its opposite edge run counter-clockwise
    about the unit normal ``k``; it lies in the triangle's plane.

    Args:
        vertices: (M, 3) m. triangles: (T, 3) int. normals: (T, 3) unit triangle normals.
        areas: (T,) m^2.
    """
    corners = [vertices[triangles[:, a]] for a in range(3)]
    return np.stack([np.cross(normals, corners[(a + 2) % 3] - corners[(a + 1) % 3]) / (2.0 * areas[:, None])
                     for a in range(3)], axis=1)


def strain_displacement(vertices: np.ndarray, triangles: np.ndarray, frames: np.ndarray,
                        areas: np.ndarray) -> np.ndarray:
    """(T, 3, 9) 1/m: maps a triangle's nodal 3D displacements to its in-plane strain.

    Rows are ``[exx, eyy, gxy]`` in the triangle's (i, j) axes; columns are
    ``(x0, y0, z0, x1, ..., z2)``, from `shape_function_gradients`.
    """
    i_axis, j_axis, k_axis = frames[:, 0], frames[:, 1], frames[:, 2]
    gradients = shape_function_gradients(vertices, triangles, k_axis, areas)
    strain = np.empty((len(triangles), 3, 9))
    for a in range(3):  # the three local nodes of every triangle at once
        gradient = gradients[:, a]  # (T, 3) 1/m
        gx = np.einsum("ij,ij->i", gradient, i_axis)[:, None]
        gy = np.einsum("ij,ij->i", gradient, j_axis)[:, None]
        columns = slice(3 * a, 3 * a + 3)
        strain[:, 0, columns] = gx * i_axis
        strain[:, 1, columns] = gy * j_axis
        strain[:, 2, columns] = gy * i_axis + gx * j_axis
    return strain


def element_stiffness(strain: np.ndarray, areas: np.ndarray, stiffness: float,
                      poisson: float) -> np.ndarray:
    """(T, 9, 9) N/m: ``A B^T D B`` for every triangle (D already includes the thickness)."""
    law = plane_stress_matrix(stiffness, poisson)
    return areas[:, None, None] * np.einsum("tsi,sr,trj->tij", strain, law, strain, optimize=True)

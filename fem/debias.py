"""A low-rank refit that removes the group-sparse estimate's shrinkage while keeping its noise level.

The group-sparse estimate (`fem.sparse_solver`) pulls every contact force towards zero: on
its support S the optimum is ``f_S = f_LS - lam M_SS^-1 n_S`` (`fem.active_set`: ``M = K^-2``,
``n_i = f_i / |f_i|``), so light presses read low. Refitting all of ``f_S`` without the
penalty removes that bias but gives every force on the support back its full freedom, and
with it the measurement noise (3 |S| unknowns fitted to the displacements, the
high-frequency ones barely observable). This refit keeps the sparse estimate's shape and
frees only a few fields on and next to its support S:

    f(theta) = f_sparse + Phi theta,
    Phi = [f_sparse, a_S e_x, a_S e_y, a_S e_z (, a_R e_x, a_R e_y, a_R e_z)]

(the sparse forces themselves, so their size; a uniform traction over the support along each
axis, a the lumped vertex areas, so the net force's direction; and, in the "support+ring"
refit, the same over the ring R of free vertices that share an edge with S, where the lasso
cut off the contact's light edge), fitted by least squares to the observed displacements
through the forward model ``u = K^-1 (f + b)``:

    theta = argmin |K^-1 Phi theta - (U - u_sparse)|^2.

Four or seven unknowns against all the free displacements: the noise they let through is
small, and the contact stays where the sparse estimate put it. Cost: one sparse solve with K's
LU for four or seven right-hand sides and a small least-squares problem.

The two refits (`REFITS`) suit different errors. On synthetic dome presses with white vertex
noise (390 vertices, 0.1 mm) "support+ring" brings the net normal force's gain from 0.6-0.9 to
0.98-1.04 (``tests/fem/test_debias.py``), and without the ring light presses still read 10-20%
low. Through the RGB-D front end the ring's fields let in more error than they remove:
"support", calibrated with it (``tars calibrate --refit support``), is the one the simulated
bubble's shipped file uses (README, "Soft bubble: accuracy"; `docs/soft-bubble.md`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

REFITS = ("support", "support+ring")  # the fields freed: see the module docstring


def support_of(forces: np.ndarray, floor: float, relative: float = 1e-9) -> np.ndarray:
    """(k,) int: vertices whose 3-vector force exceeds ``floor`` N and ``relative`` times the largest.

    ``forces`` (n,) N over free dofs, vertex-major (``K u - b`` of the sparse solve: exactly
    zero off the support up to round-off, which ``floor`` keeps out)."""
    sizes = np.linalg.norm(forces.reshape(-1, 3), axis=1)
    return np.flatnonzero((sizes > floor) & (sizes > relative * sizes.max(initial=0.0)))


def ring_of(support: np.ndarray, adjacency: sp.spmatrix) -> np.ndarray:
    """(r,) int: free vertices sharing an edge with ``support`` and not in it; ``adjacency`` the
    (n/3, n/3) free-vertex edge graph."""
    inside = np.zeros(adjacency.shape[0])
    inside[support] = 1.0
    return np.flatnonzero((adjacency @ inside > 0) & (inside == 0))


def refit_fields(forces: np.ndarray, areas: np.ndarray, support: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """(n, 7) or (n, 4) without a ring: the refit's force fields Phi over free dofs. Column 0 the
    sparse forces, N (theta_0 dimensionless); then the lumped areas along x, y, z on the support,
    then on the ring, m^2 (theta in Pa).

    Args:
        forces: (n,) N, the sparse estimate's free-dof forces.
        areas: (n / 3,) m^2, lumped areas of the free vertices.
        support: (k,) int, free vertices in contact. ring: (r,) int, free vertices around it.
    """
    patches = [support] + ([ring] if len(ring) else [])
    fields = np.zeros((len(forces), 1 + 3 * len(patches)))
    fields[:, 0] = forces
    for p, vertices in enumerate(patches):
        for axis in range(3):
            fields[3 * vertices + axis, 1 + 3 * p + axis] = areas[vertices]
    return fields


def debiased_forces(forward: spla.SuperLU, observed: np.ndarray, solved: np.ndarray, load: np.ndarray,
                    forces: np.ndarray, areas: np.ndarray, adjacency: sp.spmatrix,
                    floor: float = 0.0, refit: str = "support+ring") -> tuple[np.ndarray, np.ndarray]:
    """The refit over the free dofs: ``(displacements (n,) m, forces (n,) N)``.

    Args:
        forward: LU of the free-free stiffness K (n, n), N/m.
        observed: (n,) m, observed free displacements U.
        solved: (n,) m, the group-sparse estimate's displacements ``u = K^-1 (f + b)``.
        load: (n,) N, the pressure load b.
        forces: (n,) N, the group-sparse estimate's forces ``K u - b`` (zero off the support).
        areas: (n / 3,) m^2, lumped areas of the free vertices.
        adjacency: (n / 3, n / 3) sparse, the free vertices' edge graph.
        floor: N, forces at most this are round-off, not support (`support_of`).
        refit: one of `REFITS`: the fields on the support alone, or on the ring around it too.
    Returns the sparse estimate unchanged when it has no support.
    """
    if refit not in REFITS:
        raise ValueError(f"refit: expected one of {REFITS}, got {refit!r}")
    support = support_of(forces, floor)
    if len(support) == 0:
        return solved, forces
    ring = ring_of(support, adjacency) if refit == "support+ring" else np.zeros(0, dtype=np.int64)
    fields = refit_fields(forces, areas, support, ring)
    responses = forward.solve(fields)  # (n, 4) or (n, 7) m per unit theta: K^-1 Phi
    theta, *_ = np.linalg.lstsq(responses, observed - solved, rcond=1e-10)
    return solved + responses @ theta, forces + fields @ theta

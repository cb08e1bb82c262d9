"""The stress-free shape an inflated membrane was blown up from, found from the inflated shape.

A bubble's reference shape X is already inflated by the reference gauge pressure p0; its
stress-free shape X0 is not seen. The nonlinear membrane (`fem.nonlinear`) takes its reference
pre-stress from X0. Given E*t, the Poisson ratio and p0, the physics fixes X0: the shape from
which the membrane, rim held, is in equilibrium at X under p0,

    f_int(X; X0) = p0 a(X) n(X)    on every free vertex,

the inverse (form-finding) problem of inflation. X is fixed, so the pressure side is a constant
and the unknowns are X0's free vertices. Newton's method solves it from X0 = X. Its Jacobian
``d f_int(X; X0) / d X0`` is taken by central differences: a vertex of X0 moves the forces of
its own triangles' corners only, so vertices more than two edges apart are perturbed together
(a distance-2 colouring of the mesh, about 20 colours), 6 force evaluations per colour.

On the simulated bubble's reference (390 vertices, the simulator's own E*t and Poisson ratio)
Newton converges in 5 steps, 0.23 s on one core (`bench/bubble_reference_mesh.py`), to 0.014 mm RMS of the simulator's stress-free
mesh (``tests/fem/test_rest_shape.py`` checks a round trip: a known dome inflated, then
recovered). At other parameters an exact X0 may not exist (on the same reference at 800 N/m and
a Poisson ratio of 0.3 Newton stalls with every vertex balanced to 1.6% of its pressure force):
the shape Newton reached is kept when no free vertex is out of balance by more than
``max_imbalance`` of the largest pressure force (the model subtracts what is left, as it does for
any reference). A shape that is not an equilibrium of any inflation (an arbitrary dome, such as a
mesh fitted to a depth image: 70-100% out of balance) has no X0, and `RestShapeError` says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fem import geometry
from fem.nonlinear import MaterialTriangles, area_normals, internal_forces

DEFAULT_TOLERANCE = 1e-9  # largest free-vertex out-of-balance force, relative to the largest pressure force
# Where Newton stalls short of the tolerance, the shape it reached is kept if no free vertex is out of
# balance by more than this share of the pressure force (the model subtracts the reference's imbalance).
DEFAULT_MAX_IMBALANCE = 0.02
DEFAULT_MAX_STEPS = 30
STEP_M = 1e-7  # m, the central differences' step


class RestShapeError(ValueError):
    """No rest shape was found: Newton stalled (the shape is no inflation's) or ran out of steps."""


@dataclass(frozen=True)
class RestShape:
    """The stress-free shape found by `inflated_rest_shape`.

    Attributes:
        vertices: (M, 3) m, the stress-free shape X0 (its rim that of the reference).
        steps: Newton steps taken.
        imbalance: the largest free-vertex out-of-balance force over the largest pressure force.
    """

    vertices: np.ndarray
    steps: int
    imbalance: float


def distance_two_colouring(triangles: np.ndarray, n_vertices: int) -> tuple[np.ndarray, sp.csr_matrix]:
    """Greedy colours (M,) int with any two vertices of one colour more than two edges apart,
    and the (M, M) CSR vertex adjacency (a vertex and those sharing a triangle with it)."""
    rows = np.repeat(triangles, 3, axis=1).ravel()
    cols = np.tile(triangles, (1, 3)).ravel()
    adjacency = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_vertices, n_vertices))
    adjacency.data[:] = 1.0
    reach = (adjacency @ adjacency).tocsr()
    colours = np.full(n_vertices, -1)
    for vertex in range(n_vertices):
        taken = set(colours[reach.indices[reach.indptr[vertex]:reach.indptr[vertex + 1]]].tolist())
        colours[vertex] = next(c for c in range(n_vertices) if c not in taken)
    return colours, adjacency


def inflated_rest_shape(reference: np.ndarray, triangles: np.ndarray, rim: np.ndarray, stiffness: float,
                        poisson: float, gauge: float, tolerance: float = DEFAULT_TOLERANCE,
                        max_steps: int = DEFAULT_MAX_STEPS, max_imbalance: float = DEFAULT_MAX_IMBALANCE) -> RestShape:
    """The stress-free shape that the gauge pressure ``gauge`` inflates to ``reference``.

    Args:
        reference: (M, 3) m, the inflated (reference) shape X. triangles: (T, 3) int. rim: (R,) int,
            held fixed (validated already, as `fem.BubbleModel` does).
        stiffness: E * t, N/m. poisson: nu. gauge: Pa, p0 > 0 (outward).
        tolerance: stop when every free vertex's out-of-balance force is below this share of the
            largest pressure force p0 a.
        max_steps: Newton steps allowed.
        max_imbalance: where Newton stalls or runs out of steps above ``tolerance``, the shape it
            reached is kept if its out-of-balance share is at most this.
    Raises:
        ValueError: on a non-positive gauge. RestShapeError: when Newton stops above ``max_imbalance``.
    """
    if not gauge > 0.0:
        raise ValueError(f"gauge: expected the reference's gauge pressure, > 0 Pa, to find the rest shape it "
                         f"was inflated from; got {gauge!r}")
    reference = np.asarray(reference, dtype=np.float64)
    n = len(reference)
    load = gauge * area_normals(reference, triangles, geometry.outward_sign(reference, triangles, rim))
    scale = float(np.abs(load).max())
    free_vertex = np.ones(n, dtype=bool)
    free_vertex[rim] = False
    free = np.flatnonzero(np.repeat(free_vertex, 3))
    colours, adjacency = distance_two_colouring(triangles, n)
    pairs = adjacency.tocoo()  # (row r, column v): vertex v of X0 moves the force at r

    def out_of_balance(rest: np.ndarray) -> np.ndarray:
        return internal_forces(reference, MaterialTriangles.from_mesh(rest, triangles), stiffness, poisson) - load

    def jacobian(rest: np.ndarray) -> sp.csc_matrix:
        rows, cols, values = [], [], []
        for colour in range(colours.max() + 1):
            moved = free_vertex & (colours == colour)
            if not moved.any():
                continue
            chosen = moved[pairs.col]
            ring, vertex = pairs.row[chosen], pairs.col[chosen]
            for axis in range(3):
                shifted_up, shifted_down = rest.copy(), rest.copy()
                shifted_up[moved, axis] += STEP_M
                shifted_down[moved, axis] -= STEP_M
                change = (out_of_balance(shifted_up) - out_of_balance(shifted_down)) / (2.0 * STEP_M)
                for component in range(3):
                    rows.append(3 * ring + component)
                    cols.append(3 * vertex + axis)
                    values.append(change[ring, component])
        full = sp.csr_matrix((np.concatenate(values), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * n, 3 * n))
        return full[free][:, free].tocsc()

    rest = reference.copy()
    remainder = out_of_balance(rest)
    imbalance = float(np.abs(remainder[free_vertex]).max()) / scale
    for step in range(max_steps + 1):
        if imbalance <= tolerance:
            return RestShape(rest, step, imbalance)
        if step == max_steps:
            break
        direction = spla.spsolve(jacobian(rest), -remainder.ravel()[free])
        alpha = 1.0
        while alpha >= 1e-3:  # backtracking on the largest out-of-balance force
            trial = rest.copy()
            trial.reshape(-1)[free] += alpha * direction
            trial_remainder = out_of_balance(trial)
            trial_imbalance = float(np.abs(trial_remainder[free_vertex]).max()) / scale
            if np.isfinite(trial_imbalance) and trial_imbalance < imbalance:
                break
            alpha *= 0.5
        else:  # stalled
            break
        rest, remainder, imbalance = trial, trial_remainder, trial_imbalance
    if imbalance <= max_imbalance:
        return RestShape(rest, step, imbalance)
    raise RestShapeError(f"no rest shape inflates to this reference at E*t {stiffness:g} N/m, Poisson ratio {poisson:g} "
                         f"and {gauge:g} Pa: after {step} Newton steps a free vertex is still out of balance by "
                         f"{imbalance:.3g} of the largest pressure force (at most {max_imbalance:g} accepted; is the "
                         f"reference an inflated membrane's equilibrium?)")

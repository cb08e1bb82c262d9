"""Active-set Newton solver for the group-sparse force estimate, for contacts on a small share
of the membrane.

The problem of `fem.sparse_solver`, ``min_u 1/2 |u - U|^2 + lam sum_i |f_i|`` with
``f = K u - b``, taken with the forces ``f`` (n,) N as the variable (``u = K^-1 (f + b)``) is a
group lasso::

    minimise_f  1/2 f^T M f - q^T f + lam sum_i |f_i|,   M = K^-2,  q = K^-1 (U - K^-1 b)

(up to a constant). Its smooth part's gradient is ``-y`` with ``y = K^-1 (U - u)``: two solves
with K's sparse LU give it on every vertex, and it is the dual point the duality gap is
certified with. The optimum is zero on every vertex i with ``|y_i| <= lam`` (outside the
contact, for a sparsity weight that suppresses the noise), so the solver keeps the support
``S`` (the vertices with ``f_i != 0``) and repeats:

1. Newton on ``S``, where the objective is smooth: steps of
   ``(M_SS + lam blockdiag((I - n_i n_i^T) / |f_i|)) d = -gradient`` (a dense Cholesky of
   3|S| rows; ``M_SS`` from the cached columns of ``K^-2``, `SquareColumns`), an exact line
   search on the objective (a quadratic plus the norms), and after each step every group
   whose block optimum, the others held, is zero (``|g_i - M_ii f_i| <= lam``) is set to zero;
2. once Newton has converged on ``S``: the full gradient from two sparse solves, the
   duality gap (stop when it is at most ``tolerance * P``, as ADMM does), and the vertices
   that violate ``|y_i| <= lam`` join ``S``, each at the minimum along its steepest descent.

A warm start begins from the previous frame's forces; a cold start from zero force. The
solve gives up (returns None, so the caller runs ADMM) when the support outgrows
`MAX_SUPPORT` vertices, where a dense Newton step costs more than ADMM sweeps, or when it has
not certified the gap within `MAX_NEWTON` steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import lapack

MAX_SUPPORT = 150  # vertices; a larger support goes to ADMM (dense Newton on 3|S| rows costs ~|S|^3)
MAX_NEWTON = 60  # Newton steps one solve may take before it gives up
CACHE_BYTES = 128e6  # memory for cached columns of K^-2 (all of them up to ~1,500 free vertices)
ADD_LEAST = 8  # violators that may join the support at once, at least (else as many as it holds)
ARMIJO = 1e-4  # sufficient decrease of the line search
HALVINGS = 30  # step lengths 1, 1/2, ... the line search tries (besides the groups' closest approaches)
TINY = 1e-9  # a group this small against the largest sits at the norm's kink
NEWTON_STOP = 1e-3  # inner Newton stops when its decrement is below this share of the gap target


class SquareColumns:
    """Columns of ``K^-2`` (n, 3) per free vertex, computed on demand with two solves of K's LU
    and kept (least recently used evicted) within `CACHE_BYTES`.

    Args:
        forward: sparse LU of K (n, n), N/m.
        n: number of free dofs (3 per free vertex).
        capacity: vertices kept at most (None: as many as `CACHE_BYTES` holds, at least
            `MAX_SUPPORT`); a request may not hold more.
    """

    def __init__(self, forward: spla.SuperLU, n: int, capacity: int | None = None):
        self._forward, self._n = forward, n
        if capacity is None:
            capacity = max(min(n // 3, int(CACHE_BYTES // (24 * n))), MAX_SUPPORT)
        self.capacity = int(capacity)
        self._store: np.ndarray | None = None  # (n, 3 * capacity), m^2/N, allocated on first use
        self._slot = np.full(n // 3, -1)  # vertex -> slot
        self._owner = np.full(self.capacity, -1)  # slot -> vertex
        self._used = np.zeros(self.capacity, dtype=np.int64)  # slot -> last request
        self._clock = 0

    def dofs(self, vertices: np.ndarray) -> np.ndarray:
        """(3k,) column indices into `store` of the given (k,) free vertices, computing the
        missing ones; the store keeps them until `capacity` newer vertices are requested."""
        self._clock += 1
        missing = vertices[self._slot[vertices] < 0]
        if len(missing):
            if self._store is None:
                self._store = np.empty((self._n, 3 * self.capacity))
            free = np.flatnonzero(self._owner < 0)
            if len(free) < len(missing):
                keep = np.zeros(self.capacity, dtype=bool)
                keep[self._slot[vertices[self._slot[vertices] >= 0]]] = True
                order = np.argsort(np.where(keep, np.iinfo(np.int64).max, self._used), kind="stable")
                evicted = order[: len(missing) - len(free)]
                self._slot[self._owner[evicted]] = -1
                self._owner[evicted] = -1
                free = np.concatenate([free, evicted])
            slots = free[: len(missing)]
            unit = np.zeros((self._n, 3 * len(missing)))
            rows = (3 * missing[:, None] + np.arange(3)).ravel()
            unit[rows, np.arange(3 * len(missing))] = 1.0
            columns = self._forward.solve(self._forward.solve(unit))
            self._store[:, (3 * slots[:, None] + np.arange(3)).ravel()] = columns
            self._slot[missing], self._owner[slots] = slots, missing
        slots = self._slot[vertices]
        self._used[slots] = self._clock
        return (3 * slots[:, None] + np.arange(3)).ravel()

    @property
    def store(self) -> np.ndarray:
        """(n, 3 * capacity) m^2/N: the cached columns (index with `dofs`)."""
        return self._store


@dataclass(frozen=True)
class ActiveSetResult:
    """A certified (or abandoned) active-set solve: displacements ``u`` (n,) m, forces ``f`` (n,) N
    (exactly zero off the support), the dual point ``y`` (n,) m^2/N, objective P (m^2), the
    duality gap (m^2) and the Newton steps taken."""

    u: np.ndarray
    forces: np.ndarray
    y: np.ndarray
    objective: float
    gap: float
    iterations: int


class ActiveSetSolver:
    """Active-set Newton for the group-sparse problem of one stiffness block (see module doc).

    Args:
        stiffness: (n, n) sparse symmetric positive definite, N/m, the free-free block of K.
        forward: its sparse LU.
    """

    def __init__(self, stiffness: sp.csr_matrix, forward: spla.SuperLU):
        self.K, self._forward = stiffness, forward
        self.columns = SquareColumns(forward, stiffness.shape[0])

    def solve(self, observed: np.ndarray, load: np.ndarray, sparsity: float, initial: np.ndarray | None,
              tolerance: float, dual) -> ActiveSetResult | None:
        """Minimise for observed free displacements ``U`` (n,) m and load ``b`` (n,) N, from the
        forces ``initial`` (n,) N (None: zero); ``dual`` is the `DualBound` of this frame.

        Returns None where the support outgrows `MAX_SUPPORT` or `MAX_NEWTON` steps do not
        certify the gap (the caller then solves otherwise).
        """
        from fem.sparse_solver import feasible_multiplier

        lu, lam = self._forward, sparsity
        q = lu.solve(observed - lu.solve(load))  # -gradient at f = 0, m^2/N
        forces = np.zeros_like(observed) if initial is None else initial.copy()
        steps = 0
        while True:
            # Certificate and full KKT check at the current forces: two sparse solves.
            u = lu.solve(forces + load)
            y = lu.solve(observed - u)
            groups = forces.reshape(-1, 3)
            support = np.einsum("ij,ij->i", groups, groups) > 0.0
            objective = 0.5 * float((u - observed) @ (u - observed)) + lam * float(
                np.sqrt(np.einsum("ij,ij->i", groups, groups)).sum())
            bound = dual.offer(feasible_multiplier(y, lam, support))
            gap = objective - bound
            if gap <= tolerance * objective:
                return ActiveSetResult(u, forces, y, objective, gap, steps)
            pull = np.linalg.norm(y.reshape(-1, 3), axis=1)
            violators = np.flatnonzero(~support & (pull > lam))
            # The strongest violators first, at most as many as the support holds (at least
            # ADD_LEAST): at zero force the whole contact's displacement pulls on every vertex.
            count = int(support.sum())
            violators = violators[np.argsort(-pull[violators], kind="stable")[: max(ADD_LEAST, count)]]
            if count + len(violators) > MAX_SUPPORT or steps >= MAX_NEWTON:
                return None
            if len(violators):
                self._add(forces, q, lam, violators, y)
            elif not support.any():
                return None  # nothing to do yet no certificate: round-off, let ADMM decide
            steps = self._newton(forces, q, lam, tolerance * objective, steps)

    def _add(self, forces: np.ndarray, q: np.ndarray, lam: float, violators: np.ndarray,
             y: np.ndarray) -> None:
        """Put the ``violators`` (k,) into the support, each at the minimum along its steepest
        descent ``y_i / |y_i|``, then take the best step of the objective towards all of them at
        once (in place on ``forces`` (n,) N)."""
        groups = forces.reshape(-1, 3)
        vertices = np.union1d(np.flatnonzero(np.einsum("ij,ij->i", groups, groups) > 0.0), violators)
        M = self._block(vertices)
        rows = (3 * vertices[:, None] + np.arange(3)).ravel()
        f = forces[rows]
        gradient = M @ f - q[rows]
        new = np.isin(vertices, violators)
        pull = y.reshape(-1, 3)[vertices[new]]
        size = np.linalg.norm(pull, axis=1)
        direction = pull / size[:, None]
        diagonal = M.reshape(len(vertices), 3, len(vertices), 3)[new, :, new, :]  # (k, 3, 3)
        curvature = np.einsum("ki,kij,kj->k", direction, diagonal, direction)
        step = np.zeros((len(vertices), 3))
        step[new] = direction * ((size - lam) / curvature)[:, None]
        step = step.ravel()
        forces[rows] = _line_search(f, step, gradient, M, lam, slope=float(gradient @ step) + lam * float(
            np.linalg.norm(step.reshape(-1, 3)[new], axis=1).sum()))

    def _block(self, vertices: np.ndarray) -> np.ndarray:
        """(3k, 3k) m^2/N: ``M = K^-2`` on the given (k,) free vertices."""
        rows = (3 * vertices[:, None] + np.arange(3)).ravel()
        columns = self.columns.dofs(vertices)
        return self.columns.store[np.ix_(rows, columns)]

    def _newton(self, forces: np.ndarray, q: np.ndarray, lam: float, target: float, steps: int) -> int:
        """Newton steps on the support of ``forces`` (n,) N (in place) until the decrement is below
        NEWTON_STOP * ``target`` (m^2) or MAX_NEWTON steps in all; returns the steps count."""
        groups = forces.reshape(-1, 3)
        vertices = np.flatnonzero(np.einsum("ij,ij->i", groups, groups) > 0.0)
        if not len(vertices):
            return steps + 1
        M = self._block(vertices)
        rows = (3 * vertices[:, None] + np.arange(3)).ravel()
        f = forces[rows]
        keep = np.ones(len(vertices), dtype=bool)
        while steps < MAX_NEWTON:
            steps += 1
            live = np.repeat(keep, 3)
            M_S, f_S = M[np.ix_(live, live)], f[live]
            k = int(keep.sum())
            gradient = M_S @ f_S - q[rows[live]]
            blocks = f_S.reshape(k, 3)
            norms = np.linalg.norm(blocks, axis=1)
            normals = blocks / norms[:, None]
            hessian = M_S.copy()
            view = hessian.reshape(k, 3, k, 3)
            view[np.arange(k), :, np.arange(k), :] += (lam / norms)[:, None, None] * (
                np.eye(3) - normals[:, :, None] * normals[:, None, :])
            full_gradient = gradient + lam * normals.ravel()
            _, direction, info = lapack.dposv(hessian, -full_gradient)
            if info != 0:
                break  # not positive definite to working precision: the certificate decides
            decrement = -float(full_gradient @ direction)
            moved = _line_search(f_S, direction, gradient, M_S, lam, slope=-decrement)
            gradient = gradient + M_S @ (moved - f_S)
            full_step = np.allclose(moved, f_S + direction, rtol=0.0, atol=0.0)
            f_S = moved
            # A group whose block optimum (the others held) is zero goes to zero: exact block
            # minimisation, so the objective does not rise; one at a time where several qualify.
            # A group the step left at the kink (norm below TINY of the largest) whose block
            # optimum is not zero restarts at the minimum along its steepest descent instead:
            # Newton on the norm's smooth side cannot take it through zero.
            blocks = f_S.reshape(k, 3)
            diagonal = M_S.reshape(k, 3, k, 3)[np.arange(k), :, np.arange(k), :]  # (k, 3, 3) M_ii
            at_zero = gradient.reshape(k, 3) - np.einsum("kij,kj->ki", diagonal, blocks)
            sizes = np.linalg.norm(blocks, axis=1)
            for i in np.flatnonzero((np.linalg.norm(at_zero, axis=1) <= lam) | (sizes <= TINY * sizes.max())):
                held = gradient[3 * i:3 * i + 3] - diagonal[i] @ blocks[i]
                pull = float(np.linalg.norm(held))
                if pull <= lam:
                    new = np.zeros(3)
                else:
                    direction = -held / pull
                    new = direction * (pull - lam) / float(direction @ diagonal[i] @ direction)
                gradient = gradient + M_S[:, 3 * i:3 * i + 3] @ (new - blocks[i])
                blocks[i] = new
            f[live] = f_S
            dropped = np.zeros(len(vertices), dtype=bool)
            dropped[keep] = ~np.any(blocks != 0.0, axis=1)
            keep &= ~dropped
            if not keep.any() or (decrement <= NEWTON_STOP * target and not dropped.any() and full_step):
                break
        forces[rows] = f
        return steps


def _line_search(f: np.ndarray, step: np.ndarray, gradient: np.ndarray, M: np.ndarray, lam: float,
                 slope: float) -> np.ndarray:
    """The next point from ``f`` (m,) N along ``step`` (m,) N for the objective
    ``1/2 f^T M f - q^T f + lam sum |f_i|``, whose smooth gradient at ``f`` is ``gradient``;
    ``slope`` is the directional derivative (or an upper bound on it), m^2.

    A projected search: at step length t each group that has crossed the plane through zero
    across its own direction (``(f_i + t d_i) . f_i <= 0``, f_i != 0; a Newton step on the norms'
    smooth side overshoots a group that should vanish) is set to zero, so one step can drop
    many groups. Of t = 1, 1/2, ... (HALVINGS of them, evaluated at once with the exact change
    ``D.g + 1/2 D^T M D + lam (sum |f + D| - sum |f|)``, D the projected move) the best is
    taken; ``f`` itself if none decreases the objective by ARMIJO t times the slope.
    """
    t = 0.5 ** np.arange(HALVINGS)
    groups, moves = f.reshape(-1, 3), step.reshape(-1, 3)
    points = groups[None] + t[:, None, None] * moves[None]  # (c, k, 3)
    crossed = (np.einsum("ckj,kj->ck", points, groups) <= 0.0) & np.any(groups != 0.0, axis=1)
    points[crossed] = 0.0
    change = (points - groups[None]).reshape(len(t), -1)
    values = change @ gradient + 0.5 * np.einsum("ci,ci->c", change @ M, change) + lam * (
        np.linalg.norm(points, axis=2).sum(axis=1) - np.linalg.norm(groups, axis=1).sum())
    best = int(np.argmin(values))
    return points[best].ravel() if values[best] <= ARMIJO * t[best] * slope else f

"""ADMM solver for the group-sparse force estimate.

Problem, over the free (non-rim) dofs with the rim held at zero displacement::

    minimise_u  1/2 |u - U|^2 + lam * sum_i |f_i(u)|_2,    f(u) = K u - b

with ``K`` the free-free block of the stiffness (N/m), ``U`` the observed displacements (m),
``b = dp a n`` the pressure load (N) and ``f_i`` the 3-vector force at free vertex i.

ADMM on the split ``z = K u - b``: the u-step solves ``(I + rho K^2) u = U + rho K q``,
which is the real part of ``(I + i sqrt(rho) K)^{-1} (U + i sqrt(rho) q)`` for the real
symmetric K, so one complex sparse LU with K's own sparsity pattern (no fill from K^2)
serves every frame; its imaginary rows also give ``K u`` without a product with K. The
matrix has a positive definite Hermitian part (I), so it is factorised without pivoting. The
penalty rho lives on a ladder of powers of two, each level's factorisation cached on the
solver: a cold start begins from zero force at a level fixed on K's softest mode, warm
starts carry the previous frame's iterates and search the level from frame to frame on the
sweep counts each level took, jumping where the residual balance points when a change of
contact makes a frame take far more sweeps (`SolverState`), both within the range that K's
spectrum makes useful. The z-step is a group soft threshold. Anderson acceleration of the (z, w)
fixed-point iteration about halves the number of sweeps.

Stopping rule: the duality gap. The dual of the problem is::

    maximise_y  y . (K U - b) - 1/2 |K y|^2    subject to  |y_i|_2 <= lam,

so ``P(u) - D(y)`` for any ``y`` in the balls bounds the primal suboptimality. The primal
point is ``K^-1 (z + b)``, the displacements whose forces are exactly the thresholded split
variable (zero off the contact; it converges in far fewer sweeps than the u-step's iterate),
and the dual point is ``K^-1 (U - u)`` (the optimality condition ``u = U - K y`` read
backwards), which the imaginary part of the u-step's complex solve already holds, made
feasible (on the thresholded forces' support put on the sphere ``|y_i| = lam`` where the
optimum has it, elsewhere projected onto the ball). The best primal point seen so far is
kept, and the dual bound is the best point on the segment from the best dual point so far to
the new one (`DualBound`; the feasible set is convex). The solver stops when the gap is at
most ``tolerance * P``: the returned objective is then within ``tolerance`` (relative) of
the optimum. The primal point costs one real solve with K: gap checks are spaced by how far
the last gap was from the target, the first primal point waits for a positive dual bound
(the objective is never negative, so a lower bound <= 0 certifies nothing), and it is
refreshed only every ``PRIMAL_REFRESH`` sweeps, since it converges well ahead of the dual
point (which is nearly free, and taken at every check).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import lapack

from fem.active_set import MAX_SUPPORT, ActiveSetSolver

DEFAULT_TOLERANCE = 1e-4  # relative duality gap at which the solver stops
# Sweeps one solve may take. Every frame of the shipped presses, real and simulated, and every
# evaluation of their calibrations takes at most 755 (most fewer than 30); a solve that reaches
# the bound (a model whose parameters do not fit the data, e.g. E*t 1e-12 N/m) stops there and
# reports converged=False instead of running for seconds per frame.
MAX_SWEEPS = 2000
RELAXATION = 1.8  # ADMM over-relaxation factor (Boyd et al. 2011, sec. 3.4.3)
CHECK_SPACING = ((10.0, 1), (1000.0, 2), (np.inf, 8))  # (gap / target below, sweeps to the next gap check)
PRIMAL_REFRESH = 8  # sweeps between primal points
SURGE = 2.0  # a frame taking this many times its level's mean sweeps means the best level moved
BALANCE_SLOPE = 0.4  # decades of primal / dual residual ratio lost per penalty level (0.3-0.5 measured)
REPROBE_FRAMES = 16  # warm frames between re-probes of the penalty levels next to the best
QUICK_SOLVE = 4  # a frame solved within this many sweeps leaves the warm-start penalty alone
ANDERSON_MEMORY = 5  # past ADMM sweeps combined by Anderson acceleration (0 = plain ADMM)
COLD_PENALTY = 2.0**-5.5  # cold-start rho = COLD_PENALTY / s_min^2; tuned on dome presses (bench/)
# Residual balancing within a solve (method "auto"): every ADAPT_EVERY sweeps, up to ADAPT_TIMES
# times, while the gap is still ADAPT_EXCESS times its target or more, the penalty moves to
# level + round((balance - BALANCE_TARGET) / BALANCE_SLOPE) (at most ADAPT_STEP levels, only by 2
# or more; a target of 0.5 against 0 took the small-sparsity classes from 187-307 to 52-187 cold sweeps).
# The best fixed level of a solve ends it with a balance within about +-1.4 decades of 0 on
# every class of bench/bench_solver_robustness.py, and the best level itself moves with the
# sparsity weight (2 levels a decade: -9 at 1e-5 m^2/N, -14 at 1e-7 on the 400-vertex dome),
# which a level fixed on K alone cannot follow.
ADAPT_EVERY = 10
ADAPT_COLD, ADAPT_WARM = 30, 40  # sweeps a cold / warm start takes at its own level before balancing
ADAPT_TIMES = 4
ADAPT_EXCESS = 10.0
ADAPT_STEP = 8
BALANCE_TARGET = 0.5  # log10(primal / dual residual) the balancing aims at
# Anderson stagnation guard (method "auto"): where the gap's excess over its target has not halved
# in STALL_SWEEPS sweeps the extrapolation's history is dropped. A warm start of the demo's
# calibration at a neighbouring sparsity weight stalled at a relative gap of 1.02e-4 for 2,000
# sweeps without it (plain ADMM from there: 49 sweeps); with it, 117. Switching the
# extrapolation off at the second stall instead made a slow cold start at 5e-8 m^2/N (278
# sweeps) run to the bound; with the drop alone it takes 373.
STALL_SWEEPS = 40


class UnconvergedSolveWarning(RuntimeWarning):
    """A group-sparse solve stopped at its iteration bound before certifying its duality gap
    (`SolveResult.converged` False; `fem.BubbleModel.estimate` warns with it)."""


def spd_factor(matrix: sp.spmatrix) -> spla.SuperLU:
    """Sparse LU of a symmetric positive definite (or Hermitian-part-definite) matrix, without
    pivoting: a symmetric fill-reducing ordering on both sides."""
    return spla.splu(sp.csc_matrix(matrix), permc_spec="MMD_AT_PLUS_A",
                     options={"SymmetricMode": True, "DiagPivotThresh": 0.0})


@dataclass(frozen=True)
class SolverState:
    """ADMM iterates kept for a warm start and the penalty search's record.

    Attributes:
        z: split variable, N. w: scaled multiplier, N.
        level: the penalty level (``rho = 2**level``) they belong to.
        sweeps: each warm-start level tried since the last re-probe -> (mean sweep count,
            frames).
        frames: warm frames recorded.
        balance: ``log10(primal residual / dual residual)`` at the end of this frame's solve
            (nan if unknown). At a fixed level it falls about BALANCE_SLOPE per level of
            the penalty, and it moves when the contact changes which level is best.
        target: the level to restart the search from, after a surge (None: ``level``).
        balanced: ``level`` where in-solve balancing (method "auto") moved this frame's solve
            there from the level it started at in no more sweeps than the best level
            recorded before it took, else None.
    """

    z: np.ndarray
    w: np.ndarray
    level: int
    sweeps: dict[int, tuple[float, int]]
    frames: int
    balance: float = np.nan
    target: int | None = None
    balanced: int | None = None

    def next_level(self, clamp) -> int:
        """The level for the next warm frame: the target (or this state's level) while
        nothing is recorded; the level balancing moved the last solve to while no frame has
        started there; then an untried neighbour of the best level so far (upwards first),
        else the best. ``clamp`` keeps a level in the useful range."""
        if not self.sweeps:
            return clamp(self.level if self.target is None else self.target)
        if self.balanced is not None and clamp(self.balanced) not in self.sweeps:
            return clamp(self.balanced)
        best = min(self.sweeps, key=lambda level: self.sweeps[level][0])
        for neighbour in (clamp(best + 1), clamp(best - 1)):
            if neighbour not in self.sweeps:
                return neighbour
        return best

    def recorded(self, z: np.ndarray, w: np.ndarray, level: int, sweeps: int, balance: float,
                 clamp, start: int | None = None) -> "SolverState":
        """The state after a warm frame started at level ``start`` (None: ``level``) and solved
        in ``sweeps`` sweeps, ending at ``level`` (the one ``z``, ``w`` belong to; method "auto"
        may move it within the solve) with residual ``balance`` (nan if unknown); ``clamp``
        keeps a level in the useful range.

        The record is kept by the level a frame started at, the one `next_level` chooses (keyed
        by the level a balanced solve ended at, a neighbour the balancing always left stayed
        untried and every warm frame started there). Where the balancing moved the solve in no
        more sweeps than the best level recorded so far, the next frame starts where it went
        (`balanced`), once: a slower balanced solve is not followed (it once sent the next frame
        to 497 sweeps). The README's solver section has the sweeps before and after.
        A surge (more than SURGE times the start level's mean) at the level the frame before
        ended at means the contact moved the best level (a press starting or ending: 30 sweeps
        can become 400). The change of the residual balance since that frame says where to:
        the search restarts at ``start + round(change / BALANCE_SLOPE)`` with an empty record.
        Every REPROBE_FRAMES frames the record keeps only its best level, so both
        neighbours are tried again (the best penalty drifts as the contact changes).
        """
        start = level if start is None else start
        record = dict(self.sweeps)
        mean, count = record.get(start, (0.0, 0))
        frames = self.frames + 1
        comparable = start == self.level and np.isfinite(balance) and np.isfinite(self.balance)
        if count and sweeps > SURGE * mean and comparable:
            target = clamp(start + int(np.round((balance - self.balance) / BALANCE_SLOPE)))
            if target != start:
                return SolverState(z, w, level, {}, frames, balance, target)
        record[start] = (mean + (sweeps - mean) / (count + 1), count + 1)
        if frames % REPROBE_FRAMES == 0:
            best = min(record, key=lambda key: record[key][0])
            record = {best: record[best]}
        best_before = min((mean for mean, _ in self.sweeps.values()), default=np.inf)
        balanced = level if level != start and sweeps <= best_before else None
        return SolverState(z, w, level, record, frames, balance, balanced=balanced)


@dataclass(frozen=True)
class SolveResult:
    """Outcome of one solve: free-dof displacements ``u`` (m), the warm-start state for the next
    frame (None: start the next frame cold), and diagnostics: the objective and its certified
    duality gap (m^2), the iterations of the method that solved it and which one (`METHODS`)."""

    u: np.ndarray
    state: SolverState | None
    objective: float
    gap: float
    iterations: int
    converged: bool
    method: str = "admm"


# How a solve was done: no force in the data (u = U at once); the small-sparsity limit (a few
# fixed-point steps from the direct estimate, `GroupSparseSolver._direct_limit`); active-set
# Newton (`fem.active_set`, contacts on a small share of the membrane); ADMM (the rest).
METHODS = ("none", "direct-limit", "active-set", "admm")
SOLVE_METHODS = ("admm", "auto", "active-set")  # what a caller may ask for (`GroupSparseSolver.solve`)
DIRECT_LIMIT_STEPS = 30  # fixed-point steps the small-sparsity limit may take (each ~3 products with K)


class GroupSparseSolver:
    """Solves the group-sparse problem for one stiffness block, factorised once.

    Args:
        stiffness_free: (n, n) sparse symmetric, N/m, the free-free block of K; n = 3 * free vertices.
        forward: its LU (`spd_factor`) when the caller has one already.
    """

    def __init__(self, stiffness_free: sp.spmatrix, forward: spla.SuperLU | None = None):
        self.K = sp.csr_matrix(stiffness_free)
        self._K_csc = self.K.tocsc()
        self._factors: dict[int, spla.SuperLU] = {}
        self._forward = spd_factor(self._K_csc) if forward is None else forward
        s_max = float(abs(self.K).sum(axis=1).max())  # Gershgorin bound on the largest eigenvalue
        s_min = float(spla.eigsh(self._K_csc, k=1, sigma=0.0, which="LM", return_eigenvectors=False, tol=1e-2)[0])
        # Penalties between rho = 1 / s_max^2 and 1 / s_min^2 (K's extreme eigenvalues): outside
        # that range the u-step is data-dominated or constraint-dominated in every mode at once
        # and ADMM only slows down; the cold-start rule and the warm-start search keep to it.
        self.level_range = int(np.floor(-2.0 * np.log2(s_max))), int(np.ceil(-2.0 * np.log2(s_min)))
        self.cold_level = self._clamp(int(np.round(np.log2(COLD_PENALTY / s_min**2))))
        self._active = ActiveSetSolver(self.K, self._forward)

    def _clamp(self, level: int) -> int:
        low, high = self.level_range
        return int(min(max(level, low), high))

    def _factor(self, level: int) -> spla.SuperLU:
        """Complex LU of ``I + i sqrt(rho) K`` for ``rho = 2**level``, cached."""
        if level not in self._factors:
            n = self.K.shape[0]
            system = sp.identity(n, dtype=np.complex128, format="csc") + 1j * np.sqrt(2.0**level) * self._K_csc
            self._factors[level] = spd_factor(system)
        return self._factors[level]

    def objective(self, u: np.ndarray, observed: np.ndarray, load: np.ndarray, sparsity: float) -> float:
        """``1/2 |u - U|^2 + lam sum_i |f_i|``, m^2 (free dofs only)."""
        forces = (self.K @ u - load).reshape(-1, 3)
        return 0.5 * float(np.sum((u - observed) ** 2)) + sparsity * float(np.linalg.norm(forces, axis=1).sum())

    def solve(self, observed: np.ndarray, load: np.ndarray, sparsity: float,
              state: SolverState | None = None, tolerance: float = DEFAULT_TOLERANCE,
              max_iterations: int = MAX_SWEEPS, method: str = "admm") -> SolveResult:
        """Minimise the objective for observed free displacements ``U`` (n,) m and load ``b`` (n,) N.

        ``method`` (`SOLVE_METHODS`): "admm" runs ADMM alone (the default: the fastest measured
        on contacts, bench/bench_solver_robustness.py); "auto" first tries the small-sparsity
        limit, then ADMM; "active-set" tries the small-sparsity limit, then active-set Newton
        (when the warm start's support is small enough), then ADMM; each stops at its
        certificate. ``max_iterations`` bounds the ADMM sweeps.
        """
        if method not in SOLVE_METHODS:
            raise ValueError(f"method: expected one of {SOLVE_METHODS}, got {method!r}")
        data_force = self.K @ observed - load  # K U - b, N
        if not np.any(data_force):
            # The observation carries no force at all (a reference frame: U = 0, dp = 0): u = U
            # is the optimum, objective 0, and no dual bound would ever be positive.
            return SolveResult(observed.copy(), state, 0.0, 0.0, 0, True, "none")
        dual = DualBound(self.K, data_force)
        if method != "admm":
            limit = self._direct_limit(observed, load, sparsity, data_force, tolerance, dual)
            if limit is not None:
                u, objective, gap, steps = limit
                return SolveResult(u, state, objective, gap, steps, True, "direct-limit")
        if method == "active-set":
            initial = None if state is None else state.z
            small = initial is None or np.count_nonzero(np.any(initial.reshape(-1, 3) != 0.0, axis=1)) <= MAX_SUPPORT
            if small:
                result = self._active.solve(observed, load, sparsity, initial, tolerance, dual)
                if result is not None:
                    objective = self.objective(result.u, observed, load, sparsity)
                    gap = max(objective - dual.value, 0.0)
                    if gap <= tolerance * objective:
                        return SolveResult(result.u, self._carried(state, result.forces, result.y), objective,
                                           gap, result.iterations, True, "active-set")
        return self._admm(observed, load, sparsity, data_force, dual, state, tolerance, max_iterations,
                          adaptive=method == "auto")

    def _carried(self, state: SolverState | None, forces: np.ndarray, y: np.ndarray) -> SolverState:
        """The warm-start state after a solve by another method than ADMM: its forces as the split
        variable and its dual point as the scaled multiplier ``w = y / rho`` (the ADMM fixed
        point's), the penalty search's record kept."""
        if state is None:
            return SolverState(forces, y / 2.0**self.cold_level, self.cold_level, {}, 0)
        return replace(state, z=forces, w=y / 2.0**state.level)

    def _direct_limit(self, observed, load, sparsity, data_force, tolerance, dual):
        """The small-sparsity limit: where ``lam`` is small against the forces, every vertex carries
        force and the optimality conditions ``y_i = lam f_i / |f_i|``, ``f = K U - b - K^2 y`` are
        a contraction; iterated from the direct estimate (``y = lam (K U - b)_i / |.|``) they reach
        the certificate in a few steps. Returns ``(u, objective, gap, steps)``, or None as soon as
        a step fails to halve the gap (``lam`` too large for this: another method solves it)."""
        forces, last = data_force, np.inf
        for step in range(1, DIRECT_LIMIT_STEPS + 1):
            groups = forces.reshape(-1, 3)
            norms = np.maximum(np.linalg.norm(groups, axis=1), 1e-300)
            y = (groups * (sparsity / norms)[:, None]).ravel()
            u = observed - self.K @ y
            objective = self.objective(u, observed, load, sparsity)
            gap = objective - dual.offer(y)
            if gap <= tolerance * objective:
                return u, objective, max(gap, 0.0), step
            if gap > 0.5 * last:
                return None
            last = gap
            forces = self.K @ u - load
        return None

    def _admm(self, observed, load, sparsity, data_force, dual, state, tolerance, max_iterations,
              adaptive: bool = False) -> SolveResult:
        """ADMM (module doc) from ``state`` (None: cold), with the frame's `DualBound` ``dual``.

        ``adaptive`` (method "auto"): the penalty is also balanced within the solve (`ADAPT_EVERY`),
        a cold start from its first ADAPT_EVERY sweeps, a warm start (whose level the search
        across frames picked) only once it has taken 2 * ADAPT_EVERY sweeps."""
        K = self.K
        if state is None:
            # A cold start begins from no force anywhere (the sparse prior), at a penalty fixed
            # on K's softest mode: rho s_min^2 = COLD_PENALTY, the best level measured on dome
            # presses of 400 to 2,500 vertices (it follows the mesh as s_min does; a rule on
            # the data's force scale did not). It took about 14 sweeps against 80 from z = K U - b.
            level = self.cold_level
            z, w = np.zeros_like(data_force), np.zeros_like(data_force)
        else:
            # Warm starts search the penalty across frames: each level tried keeps its mean
            # sweep count, and the next frame runs at an untried neighbour of the best level
            # or at the best (`SolverState.next_level`); a surge of sweeps restarts the
            # search where the residual balance points (`SolverState.recorded`). The best
            # warm level is not the cold one: it sits one above it at 400 and 1,000
            # vertices, at it at 2,500. Rescaling w keeps the multiplier rho * w.
            level = state.next_level(self._clamp)
            z, w = state.z.copy(), state.w * 2.0 ** (state.level - level)
        start_level = level
        lu, rho = self._factor(level), 2.0**level
        root_rho = np.sqrt(rho)
        threshold = sparsity / rho
        best_u, best_objective, gap = observed, np.inf, np.inf
        size = len(z)
        state_now = np.concatenate([z, w])  # the fixed-point variable (z, w) of the sweeps
        z, w = state_now[:size], state_now[size:]
        acceleration = AndersonAcceleration(ANDERSON_MEMORY)
        iteration = 0
        balance = np.nan
        next_check = CHECK_SPACING[0][1]
        last_primal = 0
        rhs = np.empty(size, dtype=np.complex128)
        rhs.real = observed
        mixed, scratch, norms = np.empty(size), np.empty(size), np.empty(size // 3)
        adapted, excess = 0, np.inf
        first_adapt = ADAPT_COLD if state is None else ADAPT_WARM
        progress = (0, np.inf)  # stagnation guard: (sweep, excess) of the last halving
        for iteration in range(1, max_iterations + 1):
            # Re[(I + i s K)^-1 (U + i s q)] = (I + rho K^2)^-1 (U + rho K q), q = z - w + b,
            # s = sqrt(rho); the imaginary part is -K^-1 (U - u) / s, a dual candidate for free.
            np.subtract(z, w, out=scratch)
            scratch += load
            np.multiply(scratch, root_rho, out=rhs.imag)
            solved = lu.solve(rhs)
            # K u - b without a product with K: the imaginary rows of the complex system read
            # Im(solved) + s K u = s q, so K u - b = q - b - Im(solved) / s = z - w - Im(solved) / s.
            # mixed = relaxation * (K u - b) + (1 - relaxation) * z
            np.multiply(solved.imag, -1.0 / root_rho, out=mixed)
            mixed += z
            mixed -= w
            mixed *= RELAXATION
            np.multiply(z, 1.0 - RELAXATION, out=scratch)
            mixed += scratch
            # z-step: group soft threshold of mixed + w; then the multiplier step.
            image = np.empty(2 * size)
            z_next, w_next = image[:size], image[size:]
            np.add(mixed, w, out=scratch)
            groups = scratch.reshape(-1, 3)
            np.einsum("ij,ij->i", groups, groups, out=norms)
            np.sqrt(norms, out=norms)
            np.maximum(norms, 1e-300, out=norms)
            np.divide(threshold, norms, out=norms)
            np.subtract(1.0, norms, out=norms)
            np.maximum(norms, 0.0, out=norms)
            np.multiply(groups, norms[:, None], out=z_next.reshape(-1, 3))
            np.add(w, mixed, out=w_next)
            w_next -= z_next
            if iteration == next_check or iteration == max_iterations:
                # Dual point: K^-1 (U - u) = -s Im(solved), made feasible on the support of z
                # (norms > 0 there). Primal point: the displacements whose forces are exactly
                # the thresholded z (zero off the contact); it costs a real solve, so it is
                # refreshed only every PRIMAL_REFRESH sweeps (it converges well ahead of the
                # dual: the gap is the dual's to close). Any such pair brackets the optimum.
                # The objective is never negative, so a dual <= 0 bounds nothing: the primal
                # solve waits for a positive one (early sweeps of a warm start; a frame
                # without contact has one at once).
                best_dual = dual.offer(feasible_multiplier(-root_rho * solved.imag, sparsity, norms > 0))
                gap = best_objective - best_dual
                refresh = iteration - last_primal >= PRIMAL_REFRESH
                informative = best_dual > 0.0 or iteration == max_iterations
                if informative and (best_objective == np.inf or (gap > tolerance * best_objective and refresh)):
                    sparse_u = self._forward.solve(z_next + load)
                    # Its forces K u - b are z itself (to the solve's round-off).
                    penalty = sparsity * float(np.linalg.norm(z_next.reshape(-1, 3), axis=1).sum())
                    primal = 0.5 * float(np.sum((sparse_u - observed) ** 2)) + penalty
                    last_primal = iteration
                    if primal < best_objective:
                        best_u, best_objective = sparse_u, primal
                    gap = best_objective - best_dual
                if best_objective < np.inf and gap <= tolerance * best_objective:
                    # Residual balance for the penalty search: primal residual K u - b - z
                    # against the dual residual rho K (z_next - z) of this sweep.
                    primal_residual = np.linalg.norm(z - w - solved.imag / root_rho - z_next)
                    dual_residual = rho * np.linalg.norm(K @ (z_next - z))
                    if primal_residual > 0.0 and dual_residual > 0.0:
                        balance = float(np.log10(primal_residual / dual_residual))
                    z, w = z_next, w_next
                    break
                # Space the checks by how far the gap still is from the target.
                excess = gap / (tolerance * best_objective) if 0.0 < best_objective < np.inf else np.inf
                next_check = iteration + next(step for bound, step in CHECK_SPACING if excess <= bound)
                if adaptive and excess < np.inf:
                    if excess <= 0.5 * progress[1]:
                        progress = (iteration, excess)
                    elif iteration - progress[0] >= STALL_SWEEPS:
                        acceleration = AndersonAcceleration(ANDERSON_MEMORY)
                        progress = (iteration, excess)
            if adaptive and iteration >= first_adapt and iteration % ADAPT_EVERY == 0 \
                    and adapted < ADAPT_TIMES and excess >= ADAPT_EXCESS:
                # Residual balancing: primal residual K u - b - z_next against the dual residual
                # rho K (z_next - z) of this sweep; the balance falls BALANCE_SLOPE decades a level.
                adapted += 1
                primal_residual = np.linalg.norm(z - w - solved.imag / root_rho - z_next)
                dual_residual = rho * np.linalg.norm(K @ (z_next - z))
                if primal_residual > 0.0 and dual_residual > 0.0:
                    balance_now = np.log10(primal_residual / dual_residual)
                    shift = int(np.round((balance_now - BALANCE_TARGET) / BALANCE_SLOPE))
                    moved = self._clamp(level + int(np.clip(shift, -ADAPT_STEP, ADAPT_STEP)))
                    if abs(moved - level) >= 2:
                        # The multiplier rho * w is kept; the extrapolation's history belongs
                        # to the old penalty and is dropped.
                        w_next *= 2.0 ** (level - moved)
                        level = moved
                        lu, rho = self._factor(level), 2.0**level
                        root_rho = np.sqrt(rho)
                        threshold = sparsity / rho
                        acceleration = AndersonAcceleration(ANDERSON_MEMORY)
                        progress = (iteration, excess)
                        state_now = image
                        z, w = state_now[:size], state_now[size:]
                        continue
            state_now = acceleration.extrapolate(state_now, image)
            z, w = state_now[:size], state_now[size:]
        if best_objective < np.inf:
            # The loop took the primal point's forces from z; report its exact objective.
            best_objective = self.objective(best_u, observed, load, sparsity)
            gap = max(best_objective - dual.value, 0.0)
        converged = best_objective < np.inf and gap <= tolerance * best_objective
        if iteration <= QUICK_SOLVE:
            # Solved within a few sweeps (a frame without contact): it says nothing about
            # the penalty, so the warm start for the next frame stays what it was.
            next_state = state
        elif state is None:
            # A cold start's sweep count is not comparable with warm starts': no record yet.
            next_state = SolverState(z, w, level, {}, 0, balance)
        else:
            next_state = state.recorded(z, w, level, iteration, balance, self._clamp, start=start_level)
        return SolveResult(best_u, next_state, best_objective, gap, iteration, converged)


def feasible_multiplier(y: np.ndarray, sparsity: float, support: np.ndarray) -> np.ndarray:
    """The multiplier ``y`` (n,) m^2/N made dual feasible: groups on the primal's force
    ``support`` (M,) bool are put on their sphere |y_i| = lam (where the optimum has them; a
    shortfall there costs the bound to first order), the others projected onto their balls
    |y_i| <= lam."""
    groups = y.reshape(-1, 3)
    norms = np.maximum(np.linalg.norm(groups, axis=1), 1e-300)
    scale = np.where(support, sparsity / norms, np.minimum(1.0, sparsity / norms))
    return (groups * scale[:, None]).ravel()


class DualBound:
    """The best lower bound on the optimum from the dual feasible points offered so far.

    The dual objective ``D(y) = y . (K U - b) - 1/2 |K y|^2`` is a concave quadratic and the
    feasible set (every |y_i| <= lam) is convex, so the segment from the best point so far
    to a new one is feasible too: each offer takes the best point on it (closed form, a
    few dot products), which is never worse than either end.
    """

    def __init__(self, stiffness: sp.csr_matrix, data_force: np.ndarray):
        self._K, self._data_force = stiffness, data_force
        self._y: np.ndarray | None = None
        self._ky: np.ndarray | None = None
        self.value = -np.inf

    def offer(self, y: np.ndarray) -> float:
        """Offer a dual feasible ``y`` (n,) m^2/N; returns the bound after it, m^2."""
        ky = self._K @ y
        if self._y is None:
            self._y, self._ky = y, ky
            self.value = float(y @ self._data_force) - 0.5 * float(ky @ ky)
            return self.value
        step, image_step = y - self._y, ky - self._ky
        slope = float(step @ self._data_force) - float(self._ky @ image_step)
        curvature = float(image_step @ image_step)
        t = min(max(slope / curvature, 0.0), 1.0) if curvature > 0.0 else float(slope > 0.0)
        if t > 0.0:
            self._y, self._ky = self._y + t * step, self._ky + t * image_step
            self.value = float(self._y @ self._data_force) - 0.5 * float(self._ky @ self._ky)
        return self.value


class AndersonAcceleration:
    """Type-II Anderson acceleration of a fixed-point map x -> g(x), with a restart safeguard.

    Given the last ``memory`` iterates and their images, the next iterate is the image
    combination whose residuals ``g(x) - x`` have the least norm (Walker and Ni, 2011; as
    SCS uses it for ADMM). When the residual grows past twice the best seen, the history
    is dropped and the plain step is taken. The differences live in a ring buffer whose
    Gram matrix is updated one row per step.
    """

    def __init__(self, memory: int):
        self.memory = memory
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # previous (image, residual)
        self._image_steps: np.ndarray | None = None  # (memory, n) ring buffers
        self._residual_steps: np.ndarray | None = None
        self._gram = np.zeros((memory, memory))
        self._count = 0  # filled rows
        self._steps = 0  # rows written since the last restart (the next slot is steps % memory)
        self._best = np.inf

    def extrapolate(self, x: np.ndarray, image: np.ndarray) -> np.ndarray:
        """The next iterate from the current one ``x`` (n,) and its image ``g(x)`` (n,)."""
        residual = image - x
        size = float(residual @ residual) ** 0.5
        if self.memory == 0:
            return image
        if size > 2.0 * self._best:
            self._last, self._count, self._steps = None, 0, 0
        self._best = min(self._best, size)
        if self._last is not None:
            if self._image_steps is None:
                self._image_steps = np.empty((self.memory, len(x)))
                self._residual_steps = np.empty((self.memory, len(x)))
            slot = self._steps % self.memory
            np.subtract(image, self._last[0], out=self._image_steps[slot])
            np.subtract(residual, self._last[1], out=self._residual_steps[slot])
            self._steps += 1
            self._count = min(self._count + 1, self.memory)
            row = self._residual_steps[: self._count] @ self._residual_steps[slot]
            self._gram[slot, : self._count] = row
            self._gram[: self._count, slot] = row
        self._last = (image, residual)
        if self._count == 0:
            return image
        k = self._count
        residual_steps = self._residual_steps[:k]
        # Least squares by its k x k normal equations (k <= memory), lightly regularised.
        gram = self._gram[:k, :k].copy()
        gram.flat[:: k + 1] += 1e-10 * np.trace(gram) + 1e-300
        # LAPACK's Cholesky solve directly: numpy.linalg.solve's overhead exceeds the k^3 work.
        _, weights, info = lapack.dposv(gram, residual_steps @ residual)
        if info != 0:  # numerically singular history: restart with the plain step
            self._last, self._count, self._steps = None, 0, 0
            return image
        return image - weights @ self._image_steps[:k]

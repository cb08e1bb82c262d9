"""The group-sparse estimate against a generic convex solver (cvxpy + Clarabel)."""

import numpy as np
import pytest

cp = pytest.importorskip("cvxpy")

from fem import BubbleModel, elliptic_dome  # noqa: E402
from fem.sparse_solver import REPROBE_FRAMES, DualBound, SolverState, feasible_multiplier  # noqa: E402
from fem.synthetic import moving_press  # noqa: E402
from sparse_reference import clarabel_solution, estimate_objective  # noqa: E402

# Documented accuracy of the ADMM solve: at the default tolerance the objective is within
# 1e-4 (relative) of the optimum, certified by the duality gap. At a tight tolerance the
# vertex forces agree with an interior-point solution to 1e-3 of the largest force.
FORCE_TOLERANCE = 1e-3


@pytest.fixture(scope="module")
def problem():
    vertices, triangles, rim = elliptic_dome(80)
    model = BubbleModel(vertices, triangles, rim, stiffness=800.0, poisson=0.5)
    frames = moving_press(model, 5, noise=1e-4, rng=np.random.default_rng(1), radius=0.015)
    return model, frames


@pytest.mark.parametrize("sparsity", [1e-6, 1e-5, 1e-4])
def test_admm_matches_clarabel(problem, sparsity):
    model, frames = problem
    frame = frames[2]
    best, reference_forces = clarabel_solution(model, frame.observed, frame.delta_p, sparsity)
    tight = model.estimate(frame.observed, frame.delta_p, sparsity=sparsity, tolerance=1e-9)
    assert tight.solve.converged
    assert abs(estimate_objective(model, tight, frame.observed) - best) <= 1e-6 * best
    scale = np.abs(reference_forces).max()
    assert np.abs(tight.forces - reference_forces).max() <= FORCE_TOLERANCE * scale
    default = model.estimate(frame.observed, frame.delta_p, sparsity=sparsity)
    assert estimate_objective(model, default, frame.observed) <= best * (1 + 1e-4)
    assert np.all(tight.displacements[model.rim] == 0.0)


def test_warm_start_reaches_the_same_optimum_faster(problem):
    model, frames = problem
    sparsity = 1e-5
    previous = model.estimate(frames[1].observed, frames[1].delta_p, sparsity=sparsity, tolerance=1e-8)
    cold = model.estimate(frames[2].observed, frames[2].delta_p, sparsity=sparsity, tolerance=1e-8)
    warm = model.estimate(frames[2].observed, frames[2].delta_p, sparsity=sparsity, tolerance=1e-8,
                          initial=previous)
    assert warm.solve.converged and cold.solve.converged
    assert abs(warm.solve.objective - cold.solve.objective) <= 1e-7 * cold.solve.objective
    assert warm.solve.iterations <= cold.solve.iterations


def test_sparsity_suppresses_noise_forces(problem):
    model, frames = problem
    frame = frames[2]
    direct = model.estimate(frame.observed, frame.delta_p)
    sparse = model.estimate(frame.observed, frame.delta_p, sparsity=1e-4)
    true_zero = np.linalg.norm(frame.forces, axis=1) < 1e-6
    true_zero &= model.interior
    spurious_direct = np.linalg.norm(direct.forces[true_zero], axis=1).sum()
    spurious_sparse = np.linalg.norm(sparse.forces[true_zero], axis=1).sum()
    assert spurious_sparse < 0.5 * spurious_direct


def test_duality_gap_bounds_the_true_excess(problem):
    # The certificate: the optimum lies between the returned objective minus its reported gap
    # (the dual bound) and the returned objective, and the gap is within the tolerance.
    model, frames = problem
    previous = None
    for frame in frames:
        best = model.estimate(frame.observed, frame.delta_p, sparsity=1e-5, tolerance=1e-10).solve
        estimate = model.estimate(frame.observed, frame.delta_p, sparsity=1e-5, initial=previous)
        result = estimate.solve
        assert best.converged and result.converged
        assert result.gap <= 1e-4 * result.objective
        assert best.objective <= result.objective * (1 + 1e-12)
        assert result.objective - result.gap <= best.objective * (1 + 1e-12)
        previous = estimate


def test_forces_are_exactly_zero_off_the_contact(problem):
    # The returned solution is the displacement field of the thresholded forces, so vertices
    # outside the contact carry no force at all (not merely small ones).
    model, frames = problem
    estimate = model.estimate(frames[2].observed, frames[2].delta_p, sparsity=1e-4)
    magnitudes = np.linalg.norm(estimate.forces[model.interior], axis=1)
    zero = magnitudes <= 1e-9 * magnitudes.max()
    assert 0.3 * len(magnitudes) <= zero.sum() < len(magnitudes)


@pytest.mark.parametrize("limit", [1, 2, 3])
def test_a_solve_stopped_early_still_returns_a_bracketed_primal_point(problem, limit):
    # Primal points wait for a positive dual bound, but the last sweep always makes one: an
    # unconverged solve returns a finite objective with its honest (large) gap, never the data.
    model, frames = problem
    solver = model._sparse_solver
    free = model.free_dofs
    frame = frames[2]
    observed = frame.observed.ravel()[free]
    load = model.pressure_load(frame.delta_p).ravel()[free]
    best = model.estimate(frame.observed, frame.delta_p, sparsity=1e-4, tolerance=1e-10).solve.objective
    result = solver.solve(observed, load, 1e-4, max_iterations=limit)
    assert result.iterations == limit and np.isfinite(result.objective) and np.isfinite(result.gap)
    assert result.objective == pytest.approx(solver.objective(result.u, observed, load, 1e-4), rel=1e-12)
    assert best <= result.objective * (1 + 1e-12) and result.objective - result.gap <= best * (1 + 1e-12)


def test_dual_bound_takes_the_best_point_on_each_segment(problem):
    # D is concave on the segment from the best point so far to the offered one, and both
    # are feasible, so the bound must match a dense search of the segment and never fall.
    model, frames = problem
    solver = model._sparse_solver
    free = model.free_dofs
    frame = frames[2]
    data_force = solver.K @ frame.observed.ravel()[free] - model.pressure_load(frame.delta_p).ravel()[free]
    sparsity = 1e-5
    rng = np.random.default_rng(3)

    def dual(y):
        ky = solver.K @ y
        return y @ data_force - 0.5 * ky @ ky

    bound = DualBound(solver.K, data_force)
    best_point = None
    for _ in range(6):
        raw = rng.normal(scale=sparsity, size=len(free))
        y = feasible_multiplier(raw, sparsity, rng.random(len(free) // 3) < 0.5)
        assert np.all(np.linalg.norm(y.reshape(-1, 3), axis=1) <= sparsity * (1 + 1e-12))
        before = bound.value
        after = bound.offer(y)
        if best_point is None:
            expected = dual(y)
            best_point = y
        else:
            # D along the segment is a parabola: its vertex from three values, not from K's products
            # the bound uses (a numerical line search stops ~1e-8 off in t, and the later segments'
            # start points inherit that)
            on_segment = lambda t: dual(best_point + t * (y - best_point))  # noqa: E731
            d0, d_half, d1 = on_segment(0.0), on_segment(0.5), on_segment(1.0)
            curvature = 4.0 * (d1 - 2.0 * d_half + d0)  # D'' (D = d0 + slope t + curvature t^2 / 2)
            slope = d1 - d0 - 0.5 * curvature
            vertex = float(np.clip(-slope / curvature, 0.0, 1.0)) if curvature < 0.0 else 1.0
            candidates = {0.0: d0, 1.0: d1, vertex: on_segment(vertex)}
            t = max(candidates, key=candidates.get)
            expected = candidates[t]
            best_point = best_point + t * (y - best_point)
            assert after >= max(before, dual(y)) - 1e-12 * abs(after)
        assert after == pytest.approx(expected, rel=1e-9)


def test_penalty_search_tries_both_neighbours_then_keeps_the_best():
    clamp = lambda level: min(max(level, -10), 0)  # noqa: E731
    z = w = np.zeros(3)
    state = SolverState(z, w, -3, {}, 0)
    assert state.next_level(clamp) == -3  # nothing recorded: stay (a cold start's count is not comparable)
    state = state.recorded(z, w, -3, 18, np.nan, clamp)
    assert state.next_level(clamp) == -2  # upwards first
    state = state.recorded(z, w, -2, 22, np.nan, clamp)
    assert state.next_level(clamp) == -4  # -2 was worse: the other side
    state = state.recorded(z, w, -4, 25, np.nan, clamp)
    assert state.next_level(clamp) == -3  # both neighbours worse: the best
    state = state.recorded(z, w, -3, 16, np.nan, clamp)
    assert state.sweeps[-3] == (17.0, 2)  # running mean over the frames at that level
    # At the clamp's edge the missing neighbour is the edge itself, already tried.
    edge = SolverState(z, w, 0, {0: (10.0, 3), -1: (12.0, 1)}, 4)
    assert edge.next_level(clamp) == 0
    # Every REPROBE_FRAMES frames only the best level's record survives, so both
    # neighbours are tried again.
    while state.frames % REPROBE_FRAMES != REPROBE_FRAMES - 1:
        state = state.recorded(z, w, -3, 17, np.nan, clamp)
    state = state.recorded(z, w, -3, 17, np.nan, clamp)
    assert list(state.sweeps) == [-3] and state.next_level(clamp) == -2


def test_a_frame_without_any_force_is_solved_at_once(problem):
    # A reference frame (U = 0, dp = 0) has the optimum u = 0 with objective 0; no dual
    # bound can be positive there, so the solver must recognise it instead of sweeping to
    # its iteration limit.
    model, frames = problem
    zero = np.zeros((model.n_vertices, 3))
    previous = model.estimate(frames[2].observed, frames[2].delta_p, sparsity=1e-5)
    estimate = model.estimate(zero, 0.0, sparsity=1e-5, initial=previous)
    assert estimate.solve.converged and estimate.solve.iterations == 0
    assert estimate.solve.objective == 0.0 and np.all(estimate.forces == 0.0)
    assert estimate.solve.state is previous.solve.state  # the warm start carries over
    # A pressure change alone is a force (dp a n), and so is a displacement of a nanometre:
    # both are solved as usual.
    pressed = model.estimate(zero, 50.0, sparsity=1e-5)
    assert pressed.solve.iterations > 0 and pressed.solve.converged
    nudged = zero.copy()
    nudged[np.flatnonzero(model.interior)[0], 2] = 1e-9
    tiny = model.estimate(nudged, 0.0, sparsity=1e-5)
    assert tiny.solve.iterations > 0 and tiny.solve.converged


def test_a_surge_of_sweeps_restarts_the_penalty_search_where_the_residuals_point():
    clamp = lambda level: min(max(level, -30), -6)  # noqa: E731
    z = w = np.zeros(3)
    state = SolverState(z, w, -12, {-12: (10.0, 6), -11: (14.0, 1), -13: (15.0, 1)}, 8, balance=0.5)
    # Within SURGE of the mean: recorded as usual, whatever the balance does.
    calm = state.recorded(z, w, -12, 15, -0.7, clamp)
    assert calm.sweeps[-12] == (pytest.approx(75.0 / 7), 7) and calm.target is None
    # A surge with the balance down 1.2 decades: about three levels lower, record cleared.
    surged = state.recorded(z, w, -12, 60, -0.7, clamp)
    assert surged.sweeps == {} and surged.target == -15 and surged.next_level(clamp) == -15
    # Clamped to the useful range; a target that clamps back to the level is no restart.
    assert state.recorded(z, w, -12, 60, -0.7, lambda level: min(max(level, -14), -6)).target == -14
    edge = state.recorded(z, w, -12, 60, -0.7, lambda level: min(max(level, -12), -6))
    assert edge.target is None and edge.sweeps[-12][1] == 7
    # A surge whose balance has not moved (rounds to no shift), without a balance, or at
    # another level than the frame before: recorded as usual.
    assert state.recorded(z, w, -12, 60, 0.6, clamp).target is None
    assert state.recorded(z, w, -12, 60, np.nan, clamp).target is None
    assert state.recorded(z, w, -11, 60, -0.7, clamp).target is None
    assert SolverState(z, w, -12, {-12: (10.0, 6)}, 8).recorded(z, w, -12, 60, -0.7, clamp).target is None

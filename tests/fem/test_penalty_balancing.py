"""Method "auto" (the small-sparsity limit, else ADMM balancing its penalty within the solve) on
the sequence classes of bench/bench_solver_robustness.py: the interior-point optimum to the
certified gap, warm starts that do not move it, fewer sweeps than fixed-penalty ADMM where
the sparsity weight is small, and unconverged solves flagged and warned about."""

import warnings

import numpy as np
import pytest

cp = pytest.importorskip("cvxpy")

from fem import BubbleModel, UnconvergedSolveWarning, elliptic_dome  # noqa: E402
from fem.sparse_solver import SolverState  # noqa: E402
from fem.synthetic import press_sequence  # noqa: E402
from sparse_reference import clarabel_solution, estimate_objective  # noqa: E402


@pytest.fixture(scope="module")
def model():
    vertices, triangles, rim = elliptic_dome(150)
    return BubbleModel(vertices, triangles, rim, stiffness=800.0)


def sequence(model, kind, frames=5, noise=3e-5, seed=0):
    """(observed (M, 3) m, delta_p Pa) frames of one of `fem.synthetic.PRESS_CLASSES`."""
    return [(f.observed, f.delta_p) for f in press_sequence(model, kind, frames, noise, np.random.default_rng(seed))]


@pytest.mark.parametrize("kind", ["growing", "jumping", "two"])
@pytest.mark.parametrize("sparsity", [1e-7, 1e-5])
def test_auto_reaches_the_interior_point_optimum_on_every_class(model, kind, sparsity):
    previous = None
    for index, (observed, delta_p) in enumerate(sequence(model, kind)):
        estimate = model.estimate(observed, delta_p, sparsity=sparsity, initial=previous, method="auto")
        assert estimate.converged and estimate.solve.gap <= 1e-4 * estimate.solve.objective
        if index in (1, 3):
            best = clarabel_solution(model, observed, delta_p, sparsity)[0]
            value = estimate_objective(model, estimate, observed)
            assert best * (1 - 1e-8) <= value <= best * (1 + 1e-4)
        previous = estimate


@pytest.mark.parametrize("kind", ["growing", "jumping", "two"])
def test_warm_starts_do_not_move_the_optimum(model, kind):
    previous = None
    for observed, delta_p in sequence(model, kind, frames=6):
        warm = model.estimate(observed, delta_p, sparsity=1e-6, initial=previous, method="auto").solve
        cold = model.estimate(observed, delta_p, sparsity=1e-6, method="auto").solve
        # Each objective lies above the other's dual bound: the same optimum, to the certificate.
        assert warm.converged and cold.converged
        assert warm.objective - warm.gap <= cold.objective * (1 + 1e-12)
        assert cold.objective - cold.gap <= warm.objective * (1 + 1e-12)
        previous = model.estimate(observed, delta_p, sparsity=1e-6, initial=previous, method="auto")


def test_balancing_cuts_the_sweeps_where_the_sparsity_weight_is_small():
    # At 1e-7 m^2/N the best penalty sits several levels below the one fixed on K's softest mode;
    # on the 400-vertex dome fixed-penalty ADMM takes about 3x the sweeps of the balanced one
    # (cold, frame by frame; on small meshes the two levels are closer).
    vertices, triangles, rim = elliptic_dome(400)
    model = BubbleModel(vertices, triangles, rim, stiffness=800.0)
    fixed, balanced = [], []
    for observed, delta_p in sequence(model, "growing"):
        fixed.append(model.estimate(observed, delta_p, sparsity=1e-7).iterations)
        balanced.append(model.estimate(observed, delta_p, sparsity=1e-7, method="auto").iterations)
    assert sum(balanced) < 0.6 * sum(fixed), (balanced, fixed)


def test_a_capped_solve_is_flagged_and_warned_about(model):
    observed, delta_p = sequence(model, "growing")[2]
    for method in ("admm", "auto"):
        with pytest.warns(UnconvergedSolveWarning, match="Estimate.converged is False"):
            capped = model.estimate(observed, delta_p, sparsity=1e-6, max_iterations=3, method=method)
        assert not capped.converged and capped.iterations == 3
        assert capped.solve.gap > 1e-4 * capped.solve.objective
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnconvergedSolveWarning)
        assert model.estimate(observed, delta_p, sparsity=1e-6, method="auto").converged


def test_the_warm_start_record_is_kept_by_the_level_a_frame_started_at():
    # A balanced solve that the search started at level -12 and the balancing ended at -14 counts
    # for -12, the level the search chose; the search then tries the other neighbour of the best
    # (-13) and keeps to the best. Kept by the end level, -12 stayed untried and every warm frame
    # started there (2,500 vertices, lambda 1e-7: 170-250 sweeps a warm frame, 160-200 cold).
    z = w = np.zeros(3)
    clamp = lambda level: level  # noqa: E731
    state = SolverState(z, w, -13, {-13: (145.0, 1)}, 1)
    assert state.next_level(clamp) == -12
    after = state.recorded(z, w, -14, 209, np.nan, clamp, start=-12)
    assert after.level == -14 and after.sweeps == {-13: (145.0, 1), -12: (209.0, 1)}
    assert after.balanced is None and after.next_level(clamp) == -14  # slower than the best
    settled = after.recorded(z, w, -14, 273, np.nan, clamp, start=-14)
    assert settled.next_level(clamp) == -13
    # A balanced solve at least as fast as the best level is followed where no frame started
    # yet (the jumping press at 2,500 vertices, lambda 1e-6: up to -7, 33 sweeps a frame
    # instead of 130 at -11) ...
    climbing = SolverState(z, w, -10, {-12: (201.0, 1), -11: (128.0, 1), -10: (145.0, 1)}, 3)
    assert climbing.next_level(clamp) == -11  # the best, both its neighbours tried
    followed = climbing.recorded(z, w, -9, 128, np.nan, clamp, start=-11)
    assert followed.balanced == -9 and followed.next_level(clamp) == -9
    # ... a slower one is not (the same press at 1e-5: balanced 8 levels down in 49 sweeps, best
    # 42, the next frame there took 497).
    jumped = SolverState(z, w, -3, {-3: (42.0, 1)}, 1).recorded(z, w, -10, 49, np.nan, clamp, start=-2)
    assert jumped.balanced is None and jumped.next_level(clamp) == -4
    # Without a start (method "admm": the level never moves within a solve) it is the end level.
    assert state.recorded(z, w, -12, 150, np.nan, clamp).sweeps == {-13: (145.0, 1), -12: (150.0, 1)}


@pytest.mark.parametrize("kind", ["growing", "two"])
def test_warm_starts_take_no_more_sweeps_than_cold_ones_at_a_small_sparsity_weight(kind):
    # At 1e-7 m^2/N the support is made by the noise, new each frame, so a warm start's iterates
    # save little; what it keeps is the penalty its search found, and that must not cost sweeps.
    vertices, triangles, rim = elliptic_dome(400)
    model = BubbleModel(vertices, triangles, rim, stiffness=800.0)
    previous, warm, cold = None, [], []
    for observed, delta_p in sequence(model, kind, frames=8):
        previous = model.estimate(observed, delta_p, sparsity=1e-7, initial=previous, method="auto")
        warm.append(previous.iterations)
        cold.append(model.estimate(observed, delta_p, sparsity=1e-7, method="auto").iterations)
    assert sum(warm[1:]) <= sum(cold[1:]), (warm, cold)

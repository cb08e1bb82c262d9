"""Method "auto" (the small-sparsity limit, else ADMM balancing its penalty within the solve) on
the sequence classes of bench/bench_solver_robustness.py: the interior-point optimum to the
certified gap, warm starts that do not move it, fewer sweeps than fixed-penalty ADMM where
the sparsity weight is small, and unconverged solves flagged and warned about."""

import warnings

import numpy as np
import pytest

cp = pytest.importorskip("cvxpy")

from fem import BubbleModel, UnconvergedSolveWarning, elliptic_dome  # noqa: E402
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

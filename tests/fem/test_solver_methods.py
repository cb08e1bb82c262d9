"""The group-sparse estimate's other methods (small-sparsity limit, active-set Newton) against
cvxpy + Clarabel and against ADMM: the same certified optimum."""

import numpy as np
import pytest

cp = pytest.importorskip("cvxpy")

from fem import BubbleModel, UnconvergedSolveWarning, elliptic_dome  # noqa: E402
from fem.active_set import SquareColumns  # noqa: E402
from fem.synthetic import gaussian_press_forces, moving_press  # noqa: E402
from sparse_reference import clarabel_solution, estimate_objective  # noqa: E402


@pytest.fixture(scope="module")
def problem():
    vertices, triangles, rim = elliptic_dome(120)
    model = BubbleModel(vertices, triangles, rim, stiffness=800.0, poisson=0.5)
    frames = moving_press(model, 6, noise=3e-5, rng=np.random.default_rng(2), radius=0.015)
    return model, frames


@pytest.mark.parametrize("sparsity", [3e-6, 3e-5, 1e-4])
def test_active_set_reaches_the_interior_point_optimum(problem, sparsity):
    model, frames = problem
    frame = frames[3]
    best = clarabel_solution(model, frame.observed, frame.delta_p, sparsity)[0]
    estimate = model.estimate(frame.observed, frame.delta_p, sparsity=sparsity, method="active-set")
    assert estimate.solve.method == "active-set" and estimate.converged
    assert estimate.solve.gap <= 1e-4 * estimate.solve.objective
    value = estimate_objective(model, estimate, frame.observed)
    # Within the certified gap of the optimum, never below it (beyond Clarabel's own accuracy).
    assert best * (1 - 1e-8) <= value <= best * (1 + 1e-4)
    # Its forces are exactly zero off the support it found.
    magnitudes = np.linalg.norm(estimate.solve.state.z.reshape(-1, 3), axis=1)
    assert 0 < np.count_nonzero(magnitudes) < len(magnitudes)


def test_active_set_warm_starts_along_a_sequence_and_agrees_with_admm(problem):
    model, frames = problem
    sparsity = 1e-5
    previous = {"admm": None, "active-set": None}
    for frame in frames:
        results = {}
        for method in previous:
            estimate = model.estimate(frame.observed, frame.delta_p, sparsity=sparsity, initial=previous[method],
                                      method=method)
            assert estimate.converged
            results[method] = estimate.solve
            previous[method] = estimate
        newton, admm = results["active-set"], results["admm"]
        # Each objective lies above the other's dual bound (objective - gap): the same optimum.
        assert newton.objective - newton.gap <= admm.objective * (1 + 1e-12)
        assert admm.objective - admm.gap <= newton.objective * (1 + 1e-12)


def test_small_sparsity_limit_is_certified_in_a_few_steps(problem):
    # lambda 1e-12 m^2/N against forces of millinewtons: the direct estimate is optimal to first
    # order, and the fixed point certifies it where ADMM would take thousands of sweeps.
    model, frames = problem
    frame = frames[3]
    estimate = model.estimate(frame.observed, frame.delta_p, sparsity=1e-12, method="auto")
    assert estimate.solve.method == "direct-limit" and estimate.converged and estimate.iterations <= 5
    assert estimate.solve.gap <= 1e-4 * estimate.solve.objective
    best = clarabel_solution(model, frame.observed, frame.delta_p, 1e-12)[0]
    assert estimate_objective(model, estimate, frame.observed) <= best * (1 + 1e-4)
    direct = model.estimate(frame.observed, frame.delta_p)
    assert np.allclose(estimate.forces, direct.forces, rtol=0.0, atol=1e-3 * np.abs(direct.forces).max())


def test_the_limit_gives_way_where_lambda_is_not_small(problem):
    # At a sparsity that zeroes the noise forces the fixed point does not contract: "auto"
    # hands the frame to ADMM, with the same certificate.
    model, frames = problem
    frame = frames[3]
    estimate = model.estimate(frame.observed, frame.delta_p, sparsity=1e-5, method="auto")
    assert estimate.solve.method == "admm" and estimate.converged


def test_default_method_is_admm_and_unknown_methods_are_refused(problem):
    model, frames = problem
    frame = frames[3]
    with pytest.warns(UnconvergedSolveWarning):  # ADMM's thousand-sweep case: the cap, reported
        assert model.estimate(frame.observed, frame.delta_p, sparsity=1e-12).solve.method == "admm"
    with pytest.raises(ValueError, match="method"):
        model.estimate(frame.observed, frame.delta_p, sparsity=1e-5, method="newton")


def test_square_columns_are_those_of_the_inverse_square_and_survive_eviction(problem):
    model, _ = problem
    K = model._stiffness_free.toarray()
    inverse_square = np.linalg.inv(K @ K)
    columns = SquareColumns(model._forward_lu, len(K), capacity=4)  # evictions on a small mesh
    for request in ([0, 1], [2, 3], [4, 0], [5, 6, 7, 0]):
        vertices = np.array(request)
        dofs = columns.dofs(vertices)
        rows = (3 * vertices[:, None] + np.arange(3)).ravel()
        assert np.allclose(columns.store[:, dofs], inverse_square[:, rows], rtol=1e-8,
                           atol=1e-10 * np.abs(inverse_square).max())


def test_a_frame_with_two_contacts_needs_both_supports(problem):
    # Two separate presses: the active set must find both patches (zero force between them).
    model, _ = problem
    top = model.vertices[np.argmax(model.vertices[:, 2])]
    forces = (gaussian_press_forces(model, top + [0.02, 0.0, 0.0], 3000.0, 0.006)
              + gaussian_press_forces(model, top - [0.02, 0.0, 0.0], 3000.0, 0.006))
    observed = model.displacements_under(forces, 50.0)
    estimate = model.estimate(observed, 50.0, sparsity=3e-5, method="active-set")
    assert estimate.solve.method == "active-set" and estimate.converged
    best = clarabel_solution(model, observed, 50.0, 3e-5)[0]
    assert estimate_objective(model, estimate, observed) <= best * (1 + 1e-4)
    left = model.vertices[:, 0] < top[0]
    carried = np.linalg.norm(estimate.forces, axis=1) > 1e-3 * np.linalg.norm(estimate.forces, axis=1).max()
    assert np.any(carried & left & model.interior) and np.any(carried & ~left & model.interior)

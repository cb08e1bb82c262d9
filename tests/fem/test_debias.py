"""The low-rank refits of the group-sparse estimate (`fem.debias`): light presses at their true size."""

import numpy as np
import pytest
import scipy.sparse as sp

from fem import BubbleModel, elliptic_dome
from fem.debias import REFITS, ring_of, support_of
from fem.synthetic import moving_press

NOISE = 1e-4  # m, displacement noise of the synthetic observations


@pytest.fixture(scope="module")
def dome():
    vertices, triangles, rim = elliptic_dome(390)
    return BubbleModel(vertices, triangles, rim, stiffness=800.0, poisson=0.5)


def net_normal_gain_and_error(model, frames, **options):
    """Least-squares gain of the net z force (estimated / true) and the net-force RMSE, N."""
    truth = np.array([f.forces[model.interior].sum(axis=0) for f in frames])
    estimated = np.array([model.estimate(f.observed, f.delta_p, **options).net_force for f in frames])
    gain = float(estimated[:, 2] @ truth[:, 2] / (truth[:, 2] @ truth[:, 2]))
    return gain, float(np.sqrt(np.mean(np.sum((estimated - truth) ** 2, axis=1))))


@pytest.mark.parametrize("peak_pressure, sparsity", [(1000.0, 3e-5), (4000.0, 1e-4)])
def test_refit_removes_the_shrinkage_of_light_and_firm_presses(dome, peak_pressure, sparsity):
    frames = moving_press(dome, 8, NOISE, np.random.default_rng(4), peak_pressure=peak_pressure)
    sparse_gain, sparse_error = net_normal_gain_and_error(dome, frames, sparsity=sparsity)
    refit_gain, refit_error = net_normal_gain_and_error(dome, frames, sparsity=sparsity, debias="support+ring")
    assert sparse_gain < 0.9  # the lasso's bias the refit is for
    assert abs(refit_gain - 1.0) < 0.06, refit_gain
    assert refit_error < 0.7 * sparse_error


def test_refit_keeps_the_noise_down(dome):
    # The unpenalised refit of every force on the support would let the noise through; seven
    # fields do not: the refit's net force stays far closer than the direct estimate's.
    frames = moving_press(dome, 8, NOISE, np.random.default_rng(5), peak_pressure=2000.0)
    _, direct_error = net_normal_gain_and_error(dome, frames)
    _, refit_error = net_normal_gain_and_error(dome, frames, sparsity=3e-5, debias="support+ring")
    assert refit_error < 0.1 * direct_error


@pytest.mark.parametrize("refit", REFITS)
def test_refit_leaves_a_contact_free_frame_alone(dome, refit):
    estimate = dome.estimate(np.zeros((dome.n_vertices, 3)), 0.0, sparsity=1e-4, debias=refit)
    assert not np.any(estimate.forces)


@pytest.mark.parametrize("refit", REFITS)
def test_refit_forces_are_the_model_forces_of_its_displacements(dome, refit):
    frame = moving_press(dome, 3, NOISE, np.random.default_rng(6))[1]
    estimate = dome.estimate(frame.observed, frame.delta_p, sparsity=3e-5, debias=refit)
    np.testing.assert_allclose(estimate.forces, dome.estimate(estimate.displacements, frame.delta_p).forces,
                               atol=1e-12)
    assert not np.any(estimate.displacements[dome.rim])


@pytest.mark.parametrize("refit", REFITS)
def test_refit_is_the_least_squares_fit_of_its_fields(dome, refit):
    """An independent implementation: the fields built by hand (the sparse forces; the lumped
    areas along x, y, z over the support, and over its ring for "support+ring"), their
    displacements through a dense inverse of K, and numpy's least squares on them."""
    frame = moving_press(dome, 3, NOISE, np.random.default_rng(7), peak_pressure=1500.0)[1]
    sparse = dome.estimate(frame.observed, frame.delta_p, sparsity=3e-5)
    refitted = dome.estimate(frame.observed, frame.delta_p, sparsity=3e-5, debias=refit)
    interior = dome.interior
    forces = sparse.forces[interior]  # (n, 3) N on the free vertices
    support = np.flatnonzero(np.linalg.norm(forces, axis=1) > 1e-9 * np.abs(forces).max())
    edges = dome.triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    graph = sp.csr_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(dome.n_vertices,) * 2)
    graph = (graph + graph.T)[interior][:, interior]
    ring = np.setdiff1d(np.flatnonzero(graph[support].sum(axis=0)), support)
    np.testing.assert_array_equal(support, support_of(forces.ravel(), 1e-9 * np.abs(forces).max()))
    np.testing.assert_array_equal(ring, ring_of(support, graph))
    areas = dome.vertex_areas[interior]
    columns = [forces.ravel()]
    for patch in [support] + ([ring] if refit == "support+ring" else []):
        for axis in range(3):
            field = np.zeros_like(forces)
            field[patch, axis] = areas[patch]
            columns.append(field.ravel())
    fields = np.column_stack(columns)
    assert fields.shape[1] == {"support": 4, "support+ring": 7}[refit]
    free = dome.free_dofs
    compliance = np.linalg.inv(dome.K.toarray()[np.ix_(free, free)])
    theta, *_ = np.linalg.lstsq(compliance @ fields, (frame.observed - sparse.displacements).ravel()[free], rcond=None)
    np.testing.assert_allclose(refitted.forces[interior].ravel(), forces.ravel() + fields @ theta,
                               atol=1e-9 * np.abs(forces).max() + 1e-12)


def test_the_support_refit_lifts_a_light_press_towards_its_size(dome):
    """Without the ring the refit still frees the sparse forces' size: a light press that the
    lasso reads at 0.61 of its size reads at 0.86 (measured; the ring's 1.00 does more on these
    synthetic presses, and the module docstring says why it is not the camera's choice)."""
    frames = moving_press(dome, 8, NOISE, np.random.default_rng(4), peak_pressure=1000.0)
    sparse_gain, _ = net_normal_gain_and_error(dome, frames, sparsity=3e-5)
    support_gain, _ = net_normal_gain_and_error(dome, frames, sparsity=3e-5, debias="support")
    assert sparse_gain < 0.7
    assert support_gain > sparse_gain + 0.15


def test_an_unknown_refit_is_refused_before_any_solve(dome):
    for bad in ("ring", True, 1):
        with pytest.raises(ValueError, match="debias: expected None or one of"):
            dome.estimate(np.zeros((dome.n_vertices, 3)), 0.0, sparsity=0.0, debias=bad)

"""The low-rank refit of the group-sparse estimate (`fem.debias`): light presses at their true size."""

import numpy as np
import pytest

from fem import BubbleModel, elliptic_dome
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
    refit_gain, refit_error = net_normal_gain_and_error(dome, frames, sparsity=sparsity, debias=True)
    assert sparse_gain < 0.9  # the lasso's bias the refit is for
    assert abs(refit_gain - 1.0) < 0.06, refit_gain
    assert refit_error < 0.7 * sparse_error


def test_refit_keeps_the_noise_down(dome):
    # The unpenalised refit of every force on the support would let the noise through; seven
    # fields do not: the refit's net force stays far closer than the direct estimate's.
    frames = moving_press(dome, 8, NOISE, np.random.default_rng(5), peak_pressure=2000.0)
    _, direct_error = net_normal_gain_and_error(dome, frames)
    _, refit_error = net_normal_gain_and_error(dome, frames, sparsity=3e-5, debias=True)
    assert refit_error < 0.1 * direct_error


def test_refit_leaves_a_contact_free_frame_alone(dome):
    estimate = dome.estimate(np.zeros((dome.n_vertices, 3)), 0.0, sparsity=1e-4, debias=True)
    assert not np.any(estimate.forces)


def test_refit_forces_are_the_model_forces_of_its_displacements(dome):
    frame = moving_press(dome, 3, NOISE, np.random.default_rng(6))[1]
    estimate = dome.estimate(frame.observed, frame.delta_p, sparsity=3e-5, debias=True)
    np.testing.assert_allclose(estimate.forces, dome.estimate(estimate.displacements, frame.delta_p).forces,
                               atol=1e-12)
    assert not np.any(estimate.displacements[dome.rim])

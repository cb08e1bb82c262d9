"""Laplace's law on a closed spherical membrane, and the sign of the pressure load."""

import numpy as np
import pytest

from fem import BubbleModel, icosphere

RADIUS = 0.05  # m
STIFFNESS = 800.0  # N/m
SHRINK = 1e-4  # m, uniform inward radial displacement


def laplace_pressure(poisson: float) -> float:
    """Pa: membrane tension N = E t eps / (1 - nu) with eps = -u/R in both directions, p = 2 N / R."""
    return 2.0 * STIFFNESS * SHRINK / ((1.0 - poisson) * RADIUS**2)


def mean_pressure_error(subdivisions: int, poisson: float) -> float:
    vertices, triangles, _ = icosphere(RADIUS, subdivisions)
    model = BubbleModel(vertices, triangles, stiffness=STIFFNESS, poisson=poisson)
    shrink = -SHRINK * vertices / RADIUS
    estimate = model.estimate(shrink, delta_p=0.0)
    return estimate.normal_pressure.mean() / laplace_pressure(poisson) - 1.0


@pytest.mark.parametrize("poisson", [0.0, 0.3, 0.5])
def test_shrunk_sphere_obeys_laplace_law_at_2562_vertices(poisson):
    # Positive into the bubble: a shrunk membrane is held in by inward forces.
    assert abs(mean_pressure_error(4, poisson)) < 0.005


def test_laplace_error_converges_at_second_order():
    errors = np.array([abs(mean_pressure_error(level, 0.3)) for level in (2, 3, 4, 5)])
    spacing = 0.5 ** np.arange(4)  # each subdivision halves the edge length
    rate = np.polyfit(np.log(spacing), np.log(errors), 1)[0]
    assert 1.7 < rate < 2.3, f"observed rate {rate:.2f}, errors {errors}"


def test_pressure_rise_without_motion_reads_as_that_pressure():
    vertices, triangles, _ = icosphere(RADIUS, 3)
    model = BubbleModel(vertices, triangles)
    estimate = model.estimate(np.zeros_like(vertices), delta_p=250.0)
    np.testing.assert_allclose(estimate.normal_pressure, 250.0, rtol=1e-12)
    # The force holding the membrane against the extra pressure points into the bubble.
    assert np.all(np.einsum("ij,ij->i", estimate.forces, vertices) < 0)

"""Forces put on a dome, solved forward for displacements, are recovered by the direct estimate."""

import numpy as np

from fem import BubbleModel, elliptic_dome
from fem.synthetic import gaussian_press_forces


def test_direct_estimate_inverts_the_forward_solve():
    vertices, triangles, rim = elliptic_dome(390)
    model = BubbleModel(vertices, triangles, rim, stiffness=760.0, poisson=0.45)
    rng = np.random.default_rng(0)
    forces = rng.normal(0.0, 0.05, (model.n_vertices, 3))
    forces[model.rim] = 0.0
    displacements = model.displacements_under(forces, delta_p=300.0)
    estimate = model.estimate(displacements, delta_p=300.0)
    interior = model.interior
    error = np.abs(estimate.forces[interior] - forces[interior]).max()
    assert error < 1e-8 * np.abs(forces).max()
    np.testing.assert_allclose(estimate.net_force, forces.sum(axis=0), rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(estimate.net_torque, np.cross(vertices, forces).sum(axis=0),
                               rtol=1e-8, atol=1e-10)


def test_press_shows_contact_where_it_pushes():
    vertices, triangles, rim = elliptic_dome(390)
    model = BubbleModel(vertices, triangles, rim)
    top = vertices[np.argmax(vertices[:, 2])]
    forces = gaussian_press_forces(model, top, peak_pressure=6000.0, radius=0.008)
    estimate = model.estimate(model.displacements_under(forces, 0.0), 0.0)
    distance = np.linalg.norm(vertices - top, axis=1)
    assert estimate.contact_mask.any()
    assert distance[estimate.contact_mask].max() < 0.008 * np.sqrt(np.log(6000 / 2000)) + 0.004
    assert not estimate.contact_mask[model.rim].any()
    assert estimate.net_force[2] < 0  # pushing down into the dome
    np.testing.assert_allclose(estimate.contact_area, model.vertex_areas[estimate.contact_mask].sum())


def test_contact_normal_is_the_membrane_normal_where_it_is_pushed():
    vertices, triangles, rim = elliptic_dome(390)
    model = BubbleModel(vertices, triangles, rim)
    # A press on the side of the dome: its contact normal tilts like the membrane there.
    side = int(np.argmin(np.abs(vertices[:, 0] - 0.035) + np.abs(vertices[:, 1])))
    forces = gaussian_press_forces(model, vertices[side], peak_pressure=6000.0, radius=0.006)
    estimate = model.estimate(model.displacements_under(forces, 0.0), 0.0)
    assert np.dot(estimate.contact_normal, model.vertex_normals[side]) > 0.99
    assert estimate.contact_normal[0] > 0.2  # tilted towards +x, away from the top
    untouched = model.estimate(np.zeros_like(vertices), 0.0)
    np.testing.assert_array_equal(untouched.contact_normal, [0.0, 0.0, 1.0])

"""Properties of the assembled stiffness: rigid-body modes, symmetry, definiteness, equilibrium."""

import numpy as np
import pytest
import scipy.linalg

from fem import BubbleModel, elliptic_dome


@pytest.fixture(scope="module")
def dome():
    vertices, triangles, rim = elliptic_dome(390)
    return BubbleModel(vertices, triangles, rim, stiffness=800.0, poisson=0.4)


def relative_force(model, displacements):
    """|K U|_inf / (|K|_inf |U|_inf): zero for a motion that strains nothing."""
    force = model.K @ displacements.ravel()
    row_norm = abs(model.K).sum(axis=1).max()
    return np.abs(force).max() / (row_norm * np.abs(displacements).max())


def test_rigid_translations_give_no_force(dome):
    for axis in np.eye(3):
        assert relative_force(dome, np.tile(1e-3 * axis, (dome.n_vertices, 1))) < 1e-9


def test_infinitesimal_rotations_give_no_force(dome):
    for axis in np.eye(3):
        rotation = np.cross(1e-3 * axis, dome.vertices - [0.01, -0.02, 0.03])
        assert relative_force(dome, rotation) < 1e-9


def test_a_stretch_does_give_force(dome):
    # The rigid-motion tests above would pass for K = 0; a stretch must not.
    stretch = dome.vertices * [1e-3, 0.0, 0.0]
    assert relative_force(dome, stretch) > 1e-3


def test_stiffness_is_symmetric_positive_semidefinite(dome):
    dense = dome.K.toarray()
    scale = np.abs(dense).max()
    assert np.abs(dense - dense.T).max() < 1e-12 * scale
    eigenvalues = scipy.linalg.eigvalsh(dense)
    assert eigenvalues.min() > -1e-10 * eigenvalues.max()
    # Six rigid modes (and no more than a few mechanisms of the facetted membrane).
    assert np.sum(eigenvalues < 1e-9 * eigenvalues.max()) >= 6


def test_forces_without_pressure_balance_in_force_and_torque(dome):
    rng = np.random.default_rng(3)
    estimate = dome.estimate(rng.normal(0, 1e-3, (dome.n_vertices, 3)), delta_p=0.0)
    forces = estimate.forces  # rim reactions included
    scale = np.abs(forces).sum()
    assert np.linalg.norm(forces.sum(axis=0)) < 1e-10 * scale
    torque = np.cross(dome.vertices, forces).sum(axis=0)
    assert np.linalg.norm(torque) < 1e-10 * scale * np.abs(dome.vertices).max()


def test_stiffness_scales_with_membrane_stiffness(dome):
    doubled = dome.with_parameters(stiffness=2 * dome.stiffness)
    np.testing.assert_allclose(doubled.K.toarray(), 2 * dome.K.toarray(), rtol=1e-12, atol=1e-9)


def test_pattern_assembly_sums_the_blocks_as_coo_does(dome):
    # The cached pattern (`fem.assembly.AssemblyPattern`) against scipy's own COO duplicate sum,
    # on random blocks of the dome's triangles (every interior dof pair is shared by 2-6 blocks).
    import scipy.sparse as sp

    from fem.assembly import assemble, assembly_pattern, element_dofs

    blocks = np.random.default_rng(0).normal(size=(len(dome.triangles), 9, 9))
    dofs = element_dofs(dome.triangles)
    n = 3 * dome.n_vertices
    reference = sp.coo_matrix((blocks.ravel(), (np.repeat(dofs, 9, axis=1).ravel(), np.tile(dofs, (1, 9)).ravel())),
                              shape=(n, n)).toarray()
    assembled = assemble(blocks, dome.triangles, dome.n_vertices)
    np.testing.assert_allclose(assembled.toarray(), reference, rtol=0, atol=1e-12)
    assert assembled.has_sorted_indices and assembly_pattern(dome.triangles, dome.n_vertices) is \
        assembly_pattern(dome.triangles.copy(), dome.n_vertices)

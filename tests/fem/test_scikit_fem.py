"""The in-plane stiffness of a flat mesh against scikit-fem's P1 plane-stress elasticity."""

import numpy as np
import pytest

skfem = pytest.importorskip("skfem")
from skfem.models.elasticity import linear_elasticity  # noqa: E402

from fem import BubbleModel, elliptic_dome  # noqa: E402

YOUNG = 2.0e6  # Pa
THICKNESS = 4.0e-4  # m


@pytest.mark.parametrize("poisson", [0.0, 0.3, 0.49])
def test_flat_membrane_matches_scikit_fem_times_thickness(poisson):
    vertices, triangles, rim = elliptic_dome(150)
    vertices[:, 2] = 0.0
    model = BubbleModel(vertices, triangles, rim, stiffness=YOUNG * THICKNESS, poisson=poisson)

    mesh = skfem.MeshTri(vertices[:, :2].T.copy(), triangles.T.copy())
    basis = skfem.Basis(mesh, skfem.ElementVector(skfem.ElementTriP1()))
    # Plane-stress Lame parameters computed here: skfem's own helper changed meaning over versions.
    mu = YOUNG / (2.0 * (1.0 + poisson))
    lam = YOUNG * poisson / (1.0 - poisson**2)
    reference = (skfem.asm(linear_elasticity(lam, mu), basis) * THICKNESS).toarray()

    x_dofs, y_dofs = basis.nodal_dofs  # skfem's dof of each vertex's x and y component
    skfem_order = np.concatenate([x_dofs, y_dofs])
    ours_order = np.concatenate([3 * np.arange(len(vertices)), 3 * np.arange(len(vertices)) + 1])
    ours = model.K.toarray()
    in_plane = ours[np.ix_(ours_order, ours_order)]
    np.testing.assert_allclose(in_plane, reference[np.ix_(skfem_order, skfem_order)],
                               atol=1e-10 * np.abs(reference).max())
    # A flat membrane has no out-of-plane stiffness and no coupling to it.
    z_dofs = 3 * np.arange(len(vertices)) + 2
    assert np.abs(ours[z_dofs]).max() < 1e-12 * np.abs(reference).max()

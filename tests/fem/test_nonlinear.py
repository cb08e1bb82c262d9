"""The geometrically nonlinear membrane (`fem.nonlinear`): tangents, linear limit, objectivity,
finite-strain Laplace law and Hencky's large-deflection solution of a flat circular membrane."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from fem import BubbleModel, elliptic_dome, geometry, icosphere, validation
from fem.nonlinear import NonlinearMembrane, internal_forces, solve_equilibrium

STIFFNESS = 800.0  # N/m, E * t
POISSON = 0.3


@pytest.fixture(scope="module")
def dome():
    vertices, triangles, rim = elliptic_dome(80)
    return BubbleModel(vertices, triangles, rim, stiffness=STIFFNESS, poisson=POISSON)


def finite_difference_jacobian(membrane, displacements, delta_p, step=1e-7):
    """(3M, 3M) N/m: central differences of the residual, one dof at a time."""
    n = displacements.size
    jacobian = np.empty((n, n))
    for k in range(n):
        shift = np.zeros(n)
        shift[k] = step
        shift = shift.reshape(-1, 3)
        jacobian[:, k] = (membrane.residual(displacements + shift, delta_p)
                          - membrane.residual(displacements - shift, delta_p)).ravel() / (2 * step)
    return jacobian


@pytest.mark.parametrize("state", ["unstressed", "gauge and pretension", "inflated from a rest shape"])
def test_tangent_is_the_jacobian_of_the_residual(dome, state):
    rng = np.random.default_rng(1)
    options = {"unstressed": {}, "gauge and pretension": {"gauge": 1500.0, "tension": 30.0},
               "inflated from a rest shape": {"gauge": 1500.0, "rest": 0.97 * dome.vertices}}[state]
    membrane = NonlinearMembrane.build(dome.vertices, dome.triangles, dome.rim, STIFFNESS, POISSON, **options)
    displacements = rng.normal(0.0, 3e-3, dome.vertices.shape)  # m: large against the 80-vertex spacing
    tangent = membrane.tangent(displacements, 200.0).toarray()
    jacobian = finite_difference_jacobian(membrane, displacements, 200.0)
    # Central differences of a smooth residual at h = 1e-7 m: truncation and round-off ~1e-9.
    assert np.abs(tangent - jacobian).max() < 1e-7 * np.abs(jacobian).max()


def test_tangent_at_the_unstressed_reference_is_the_linear_stiffness(dome):
    tangent = dome.nonlinear.tangent(np.zeros_like(dome.vertices), 0.0)
    assert abs(tangent - dome.K).max() < 1e-12 * abs(dome.K).max()


def test_nonlinear_and_linear_estimates_agree_to_first_order(dome):
    rng = np.random.default_rng(2)
    direction = rng.normal(0.0, 1.0, dome.vertices.shape)
    direction[dome.rim] = 0.0
    nonlinear = BubbleModel(dome.vertices, dome.triangles, dome.rim, STIFFNESS, POISSON, membrane="nonlinear")
    gaps, sizes = [], []
    for scale in (2e-4, 1e-4, 5e-5):  # m of displacement, with the pressure change scaled alike
        displacements, delta_p = scale * direction, 1e5 * scale
        linear_forces = dome.estimate(displacements, delta_p).forces
        gaps.append(np.abs(nonlinear.estimate(displacements, delta_p).forces - linear_forces).max())
        sizes.append(np.abs(linear_forces).max())
    ratios = np.array(gaps[:-1]) / np.array(gaps[1:])
    # Second order: halving (U, dp) quarters the difference while the forces only halve.
    np.testing.assert_allclose(ratios, 4.0, rtol=0.05)
    assert gaps[-1] < 0.05 * sizes[-1]


def test_rigid_motion_of_the_unloaded_membrane_gives_no_force(dome):
    rotation = Rotation.from_rotvec(np.array([0.3, -0.5, 0.8]) * 1.4)  # about 80 degrees
    moved = rotation.apply(np.array(dome.vertices)) + [0.02, -0.01, 0.05]
    displacements = moved - dome.vertices
    nonlinear = BubbleModel(dome.vertices, dome.triangles, dome.rim, STIFFNESS, POISSON, membrane="nonlinear")
    scale = STIFFNESS * np.abs(displacements).max()  # N: what a strain of this size would give
    assert np.abs(nonlinear.estimate(displacements, 0.0).forces).max() < 1e-10 * scale
    # The linear model reads the same large rotation as a stretch: large spurious forces.
    assert np.abs(dome.estimate(displacements, 0.0).forces).max() > 0.05 * scale


def test_pre_stress_rotates_with_the_membrane(dome):
    membrane = NonlinearMembrane.build(dome.vertices, dome.triangles, dome.rim, STIFFNESS, POISSON, tension=40.0)
    rotation = Rotation.from_rotvec([0.0, 1.2, 0.4])
    vertices = np.array(dome.vertices)
    at_reference = internal_forces(vertices, membrane.material, STIFFNESS, POISSON, membrane.prestress)
    rotated = internal_forces(rotation.apply(vertices), membrane.material, STIFFNESS, POISSON,
                              membrane.prestress)
    np.testing.assert_allclose(rotated, rotation.apply(at_reference), atol=1e-12 * np.abs(at_reference).max())


@pytest.mark.parametrize("stretch", [1.05, 1.3])
def test_inflated_sphere_obeys_the_finite_strain_laplace_law(stretch):
    # A sphere of rest radius R0 inflated to R = stretch R0: equibiaxial Green strain
    # (stretch^2 - 1) / 2, St. Venant-Kirchhoff tension N = E t E / (1 - nu) (the Cauchy
    # resultant equals S for an equibiaxial in-plane stretch), pressure p = 2 N / R.
    radius = 0.05
    rest, triangles, _ = icosphere(radius / stretch, 4)
    reference = rest * stretch
    green = 0.5 * (stretch**2 - 1.0)
    gauge = 2.0 * STIFFNESS * green / ((1.0 - POISSON) * radius)
    model = BubbleModel(reference, triangles, stiffness=STIFFNESS, poisson=POISSON, membrane="nonlinear",
                        rest_vertices=rest, reference_gauge=gauge)
    imbalance = model.nonlinear.reference_forces  # f_int(X) - p0 a n: zero at exact equilibrium
    normal = np.einsum("ij,ij->i", imbalance, model.vertex_normals) / model.vertex_areas
    # 2562 vertices: the linear model's Laplace test reaches 0.5% at this refinement.
    assert np.abs(normal).mean() < 0.005 * gauge


def hencky_constant(poisson: float) -> float:
    """w0 / (a (p a / E t)^(1/3)) of Hencky's clamped circular membrane, by shooting.

    Dimensionless radial stress s(rho) = N_r / (E t q^(2/3)), q = p a / (E t):
    ``s'' + 3 s' / rho = -1 / (8 s^2)``, ``s'(0) = 0``, ``(1 - nu) s(1) + s'(1) = 0`` (no radial
    displacement at the rim); the slope is ``w' = -rho / (2 s)``.
    """
    def shoot(s0, height=False):
        r0 = 1e-6
        curvature = -1.0 / (64.0 * s0**2)  # series start s = s0 + c rho^2

        def rates(rho, y):
            return [y[1], -1.0 / (8.0 * y[0] ** 2) - 3.0 * y[1] / rho, rho / (2.0 * y[0])]

        end = solve_ivp(rates, (r0, 1.0), [s0 + curvature * r0**2, 2 * curvature * r0, r0**2 / (4 * s0)],
                        rtol=1e-11, atol=1e-13).y[:, -1]
        return end[2] if height else (1.0 - poisson) * end[0] + end[1]

    return shoot(brentq(shoot, 0.1, 2.0, xtol=1e-14), height=True)


def flat_disc_centre_deflection(n_vertices: int, load: float, radius: float = 0.05) -> float:
    """w0 / (a q^(1/3)) of the FEM disc with a clamped rim under pressure q E t / a, by Newton."""
    vertices, triangles, rim = elliptic_dome(n_vertices, semi_axes=(radius, radius))
    vertices[:, 2] = 0.0
    vertices, triangles, rim = validation.membrane_mesh(vertices, triangles, rim)
    membrane = NonlinearMembrane.build(vertices, triangles, rim, STIFFNESS, POISSON)
    free = np.setdiff1d(np.arange(len(vertices)), rim)
    free_dofs = (3 * free[:, None] + np.arange(3)).ravel()
    rho2 = (vertices[:, 0] ** 2 + vertices[:, 1] ** 2) / radius**2
    # A flat membrane has no out-of-plane stiffness: start Newton from a small bulge.
    start = np.zeros_like(vertices)
    start[:, 2] = 0.5 * radius * load ** (1 / 3) * (1.0 - rho2)
    pressure = load * STIFFNESS / radius
    solve = solve_equilibrium(membrane, np.zeros_like(vertices), pressure, free_dofs, initial=start)
    assert solve.converged, solve
    centre = np.argmin(rho2)
    return solve.displacements[centre, 2] / (radius * load ** (1 / 3))


def test_hencky_constant_matches_the_literature():
    # Hencky's series (Chien's correction) gives 0.653 for nu = 0.3; Timoshenko's one-term
    # energy approximation gives 0.662.
    assert abs(hencky_constant(0.3) - 0.653) < 0.001


def test_inflated_flat_membrane_follows_hencky_with_refinement():
    exact = hencky_constant(POISSON)
    # q = 1e-4: deflection 3% of the radius, strain ~2e-3, where the Foppl-Hencky theory
    # (moderate rotations, small strain) and the exact Green-Lagrange membrane agree to ~0.1%.
    errors = np.array([abs(flat_disc_centre_deflection(n, 1e-4) / exact - 1.0) for n in (100, 400, 1600)])
    assert errors[-1] < 0.003, errors
    assert errors[0] < 0.02 and np.all(np.diff(errors) < 0), errors


def test_hencky_cube_root_law():
    # Eight times the pressure: twice the deflection (w0 ~ p^(1/3)), a purely nonlinear law.
    ratio = flat_disc_centre_deflection(400, 8e-4) / flat_disc_centre_deflection(400, 1e-4)
    assert abs(ratio - 1.0) < 0.01  # both are normalised by q^(1/3)


def test_pressure_rise_without_motion_reads_as_that_pressure():
    vertices, triangles, _ = icosphere(0.05, 3)
    model = BubbleModel(vertices, triangles, membrane="nonlinear")
    estimate = model.estimate(np.zeros_like(vertices), delta_p=250.0)
    np.testing.assert_allclose(estimate.normal_pressure, 250.0, rtol=1e-12)


def test_forward_and_inverse_are_consistent(dome):
    # Pre-tensioned like an inflated bubble: a membrane without tension has no stiffness
    # against compression (no bending), so a press into an unstressed dome has no stable
    # equilibrium to solve for.
    model = BubbleModel(dome.vertices, dome.triangles, dome.rim, STIFFNESS, POISSON, membrane="nonlinear",
                        reference_gauge=1500.0, pretension=30.0)
    top = model.vertices[np.argmax(model.vertices[:, 2])]
    distance = np.linalg.norm(model.vertices - top, axis=1)
    forces = -np.exp(-(distance / 0.015) ** 2)[:, None] * model.vertex_normals * 0.2  # N, up to 0.2 N a vertex
    forces[model.rim] = 0.0
    displacements = model.displacements_under(forces, 100.0)
    assert np.abs(displacements).max() > 2e-3  # m: a press far past the linear range
    estimate = model.estimate(displacements, 100.0)
    interior = model.interior
    np.testing.assert_allclose(estimate.forces[interior], forces[interior], atol=1e-8 * np.abs(forces).max())


def test_membrane_options_are_validated(dome):
    with pytest.raises(ValueError, match="membrane"):
        BubbleModel(dome.vertices, dome.triangles, dome.rim, membrane="plastic")
    with pytest.raises(ValueError, match="membrane"):
        BubbleModel(dome.vertices, dome.triangles, dome.rim, rest_vertices=dome.vertices)
    with pytest.raises(ValueError, match="rest_vertices"):
        BubbleModel(dome.vertices, dome.triangles, dome.rim, membrane="nonlinear", rest_vertices=dome.vertices[:5])
    with pytest.raises(ValueError, match="pretension"):
        BubbleModel(dome.vertices, dome.triangles, dome.rim, membrane="nonlinear", rest_vertices=dome.vertices,
                    pretension=10.0)
    model = BubbleModel(dome.vertices, dome.triangles, dome.rim, membrane="nonlinear")
    with pytest.raises(ValueError, match="expand_at"):
        model.estimate(np.zeros_like(dome.vertices), 0.0, sparsity=1e-4, expand_at="reference")
    assert model.with_parameters(stiffness=1000.0).membrane == "nonlinear"


@pytest.fixture(scope="module")
def inflated():
    """A 390-vertex dome pre-tensioned like an inflated bubble, and the linear model of its mesh."""
    vertices, triangles, rim = elliptic_dome(390)
    return (BubbleModel(vertices, triangles, rim, STIFFNESS, 0.5, membrane="nonlinear", reference_gauge=1500.0,
                        pretension=40.0),
            BubbleModel(vertices, triangles, rim, STIFFNESS, 0.5))


def test_group_sparse_estimate_tends_to_the_direct_one_as_sparsity_vanishes(inflated):
    model, _ = inflated
    rng = np.random.default_rng(7)
    displacements = rng.normal(0.0, 1e-3, model.vertices.shape)
    displacements[model.rim] = 0.0
    direct = model.estimate(displacements, 80.0)
    sparse = model.estimate(displacements, 80.0, sparsity=1e-9, method="auto")  # the small-sparsity limit
    assert sparse.converged
    np.testing.assert_allclose(sparse.net_force, direct.net_force, atol=1e-3 * np.abs(direct.forces).sum())


@pytest.mark.parametrize("peak_pressure", [3000.0, 6000.0])
def test_group_sparse_estimate_of_a_large_press_reads_its_true_size(inflated, peak_pressure):
    # Ground truth from the nonlinear forward problem (a press of several mm, beyond the linear
    # range), observed with 0.1 mm white noise; the group-sparse estimate with the refit, its
    # forces expanded about the observation (with the expansion about a first linearised
    # estimate, the 6 mm press reads 19% high: that estimate is pulled off the large shape).
    from fem.synthetic import gaussian_press_forces

    model, linear = inflated
    top = model.vertices[np.argmax(model.vertices[:, 2])]
    forces = gaussian_press_forces(model, top, peak_pressure, 0.008, shear=(0.1, 0.0, 0.0))
    displacements = model.displacements_under(forces, 50.0)
    observed = displacements + np.random.default_rng(8).normal(0.0, 1e-4, displacements.shape)
    observed[model.rim] = 0.0
    truth = forces[model.interior].sum(axis=0)
    estimate = model.estimate(observed, 50.0, sparsity=3e-5, debias="support+ring", expand_at="observation")
    assert estimate.converged
    assert abs(estimate.net_force[2] / truth[2] - 1.0) < 0.05, (estimate.net_force, truth)
    if peak_pressure == 6000.0:  # 6.5 mm: the linear model, same estimate, reads 20% off
        linear_force = linear.estimate(observed, 50.0, sparsity=3e-5, debias="support+ring").net_force
        assert abs(linear_force[2] / truth[2] - 1.0) > 0.15


def test_forces_of_a_large_deformation_balance_in_force_and_torque(dome):
    # No pressure: the internal forces of any deformed shape are in equilibrium, their torque
    # taken about the deformed positions (the nonlinear estimate's net_torque convention).
    model = BubbleModel(dome.vertices, dome.triangles, dome.rim, STIFFNESS, POISSON, membrane="nonlinear")
    displacements = np.random.default_rng(9).normal(0.0, 5e-3, dome.vertices.shape)
    estimate = model.estimate(displacements, 0.0)
    scale = np.abs(estimate.forces).sum()
    assert np.linalg.norm(estimate.forces.sum(axis=0)) < 1e-12 * scale
    torque = np.cross(dome.vertices + displacements, estimate.forces).sum(axis=0)
    assert np.linalg.norm(torque) < 1e-12 * scale * np.abs(dome.vertices).max()
    rim = np.cross((dome.vertices + displacements)[dome.rim], estimate.forces[dome.rim]).sum(axis=0)
    np.testing.assert_allclose(estimate.net_torque, -rim, atol=1e-12 * scale)


def test_each_of_the_two_sparse_solves_warm_starts_from_its_own_last_state(inflated):
    # The nonlinear group-sparse estimate solves two problems a frame (linearised, then with the
    # higher-order forces of the first); each carries its own warm start, so the same frame
    # estimated again is certified at once by both (its first solve, started from the second
    # problem's state instead, took 25 sweeps here).
    from fem.synthetic import gaussian_press_forces

    model, _ = inflated
    top = model.vertices[np.argmax(model.vertices[:, 2])]
    forces = gaussian_press_forces(model, top, 3000.0, 0.008, shear=(0.1, 0.0, 0.0))
    observed = model.displacements_under(forces, 50.0)
    observed += np.random.default_rng(3).normal(0.0, 1e-4, observed.shape)
    observed[model.rim] = 0.0
    first = model.estimate(observed, 50.0, sparsity=3e-5)
    assert first.linearised is not None and first.linearised.iterations > 5
    again = model.estimate(observed, 50.0, sparsity=3e-5, initial=first)
    assert again.linearised.iterations <= 2 and again.solve.iterations <= 2
    np.testing.assert_allclose(again.net_force, first.net_force, atol=1e-3 * np.abs(forces).sum())
    linear = BubbleModel(model.vertices, model.triangles, model.rim, STIFFNESS, 0.5).estimate(observed, 50.0,
                                                                                              sparsity=3e-5)
    assert linear.linearised is None


def test_a_lowered_dome_keeps_the_rim_and_scales_heights_in_any_pose(dome):
    rotation = Rotation.from_euler("xyz", [0.4, -0.3, 1.1]).as_matrix()
    shift = np.array([0.1, -0.2, 0.3])
    posed = dome.vertices @ rotation.T + shift
    rim_z = dome.vertices[dome.rim, 2].mean()
    lowered = geometry.lowered_dome(posed, dome.rim, 0.9)
    expected = dome.vertices.copy()
    expected[:, 2] = rim_z + 0.9 * (dome.vertices[:, 2] - rim_z)
    np.testing.assert_allclose(lowered, expected @ rotation.T + shift, atol=1e-12)
    np.testing.assert_array_equal(geometry.lowered_dome(posed, dome.rim, 1.0), posed)


def test_the_rest_height_ratio_is_a_rest_shape(dome):
    options = dict(stiffness=STIFFNESS, poisson=POISSON, membrane="nonlinear")
    by_ratio = BubbleModel(dome.vertices, dome.triangles, dome.rim, rest_height_ratio=0.95, **options)
    by_shape = BubbleModel(dome.vertices, dome.triangles, dome.rim, **options,
                           rest_vertices=geometry.lowered_dome(dome.vertices, dome.rim, 0.95))
    unstressed = BubbleModel(dome.vertices, dome.triangles, dome.rim, **options)
    displacements = np.random.default_rng(3).normal(0.0, 1e-3, dome.vertices.shape)
    displacements[dome.rim] = 0.0
    np.testing.assert_array_equal(by_ratio.estimate(displacements, 50.0).forces,
                                  by_shape.estimate(displacements, 50.0).forces)
    np.testing.assert_array_equal(
        BubbleModel(dome.vertices, dome.triangles, dome.rim, rest_height_ratio=1.0, **options)
        .estimate(displacements, 50.0).forces, unstressed.estimate(displacements, 50.0).forces)
    rebuilt = by_ratio.with_parameters(stiffness=2 * STIFFNESS)
    assert rebuilt.rest_height_ratio == 0.95 and rebuilt.stiffness == 2 * STIFFNESS
    assert by_ratio.with_parameters(rest_height_ratio=0.9).rest_height_ratio == 0.9
    for bad, match in ((0.0, "rest_height_ratio"), (1.2, "rest_height_ratio"), (np.nan, "rest_height_ratio")):
        with pytest.raises(ValueError, match=match):
            BubbleModel(dome.vertices, dome.triangles, dome.rim, rest_height_ratio=bad, **options)
    with pytest.raises(ValueError, match="rest_height_ratio"):
        BubbleModel(dome.vertices, dome.triangles, dome.rim, rest_height_ratio=0.9, rest_vertices=dome.vertices,
                    **options)
    with pytest.raises(ValueError, match="membrane"):
        BubbleModel(dome.vertices, dome.triangles, dome.rim, rest_height_ratio=0.9)


def test_the_inflation_pre_stress_stiffens_the_membrane_against_a_dent_in_proportion_to_the_stretch(dome):
    # A tensioned membrane resists a normal dent with its tension (T times the change of
    # curvature, on top of the stretching that an unstressed one feels), and the tension that
    # inflating a lowered dome leaves grows with the stretch, to first order as 1 - ratio.
    top = dome.vertices[np.argmax(dome.vertices[:, 2])]
    bump = np.exp(-(np.linalg.norm(dome.vertices - top, axis=1) / 0.015) ** 2)
    displacements = bump[:, None] * np.array([0.0, 0.0, -2e-3])
    displacements[dome.rim] = 0.0
    ratios = (1.0, 0.99, 0.98, 0.95)
    pushes = []
    for ratio in ratios:
        model = BubbleModel(dome.vertices, dome.triangles, dome.rim, stiffness=STIFFNESS, poisson=POISSON,
                            membrane="nonlinear", rest_height_ratio=ratio)
        pushes.append(abs(model.estimate(displacements, 0.0).net_force[2]))
    added = np.array(pushes[1:]) - pushes[0]
    assert np.all(added > 0.1 * pushes[0]), pushes  # measured: +0.0006 N of 0.0041 N at 0.99
    per_stretch = added / (1.0 - np.array(ratios[1:]))
    assert per_stretch.max() < 1.25 * per_stretch.min(), per_stretch  # measured: 0.062-0.068 N


def test_newton_step_solves_a_system_that_needs_pivoting():
    # The unpivoted LU in the symmetric ordering is tried first. On 2 x 2 blocks [[1e-13, 1], [1, 1]]
    # (an indefinite matrix whose diagonal pivot is nearly zero) it loses every digit (its residual
    # is ~1e12 of the right-hand side's), so the check must reject it and the pivoted solve take over.
    import scipy.sparse as sp

    from fem.nonlinear import _newton_step

    rng = np.random.default_rng(2)
    coupling = sp.random(40, 40, density=0.05, random_state=5)
    near_zero_pivots = sp.kron(sp.eye(20), sp.csr_matrix([[1e-13, 1.0], [1.0, 1.0]])) + 1e-3 * (
        coupling - sp.diags(coupling.diagonal()))
    definite = sp.random(40, 40, density=0.1, random_state=3) + 40.0 * sp.eye(40)
    for matrix in (definite.tocsc(), near_zero_pivots.tocsc()):
        remainder = rng.normal(size=40)
        step = _newton_step(matrix, remainder)
        np.testing.assert_allclose(matrix @ step, -remainder, atol=1e-9)

"""Bad input is rejected at the entry point with a ValueError naming the argument."""

import numpy as np
import pytest

from fem import BubbleModel, elliptic_dome, icosphere


@pytest.fixture(scope="module")
def mesh():
    return elliptic_dome(60)


def build(mesh, **changes):
    vertices, triangles, rim = mesh
    arguments = dict(vertices=vertices, triangles=triangles, boundary=rim)
    arguments.update(changes)
    return BubbleModel(**arguments)


@pytest.mark.parametrize("changes, argument", [
    (dict(vertices=np.zeros((60, 2))), "vertices"),
    (dict(vertices=np.full((60, 3), np.nan)), "vertices"),
    (dict(vertices=np.full((60, 3), np.inf)), "vertices"),
    (dict(triangles=np.zeros((5, 4), dtype=int)), "triangles"),
    (dict(triangles=np.array([[0, 1, 99]])), "triangles"),
    (dict(triangles=np.array([[0, 1, 1]])), "triangles"),
    (dict(triangles=np.array([[0.5, 1, 2]])), "triangles"),
    (dict(boundary=[0, 1, 500]), "boundary"),
    (dict(boundary=[-1]), "boundary"),
    (dict(boundary=[3, 3]), "boundary"),
    (dict(stiffness=0.0), "stiffness"),
    (dict(stiffness=-5.0), "stiffness"),
    (dict(stiffness=float("nan")), "stiffness"),
    (dict(poisson=0.51), "poisson"),
    (dict(poisson=-0.1), "poisson"),
])
def test_bad_model_arguments_are_named(mesh, changes, argument):
    with pytest.raises(ValueError, match=rf"^{argument}:"):
        build(mesh, **changes)


def test_duplicated_triangle_is_rejected(mesh):
    vertices, triangles, rim = mesh
    with pytest.raises(ValueError, match=r"^triangles: .*duplicated"):
        BubbleModel(vertices, np.vstack([triangles, triangles[:1, ::-1]]), rim)


def test_degenerate_triangle_is_rejected(mesh):
    vertices, triangles, rim = mesh
    vertices = vertices.copy()
    a, b, c = triangles[0]
    vertices[c] = 0.5 * (vertices[a] + vertices[b])  # collinear corners
    with pytest.raises(ValueError, match=r"^triangles: .*degenerate"):
        BubbleModel(vertices, triangles, rim)


def test_inconsistent_winding_is_rejected(mesh):
    vertices, triangles, rim = mesh
    flipped = triangles.copy()
    flipped[0] = flipped[0, ::-1]
    with pytest.raises(ValueError, match=r"^triangles: inconsistent winding"):
        BubbleModel(vertices, flipped, rim)


def test_unused_vertex_is_rejected(mesh):
    vertices, triangles, rim = mesh
    with pytest.raises(ValueError, match=r"^vertices: vertex 60"):
        BubbleModel(np.vstack([vertices, [0, 0, 1.0]]), triangles, rim)


def test_sparse_estimate_needs_a_fixed_vertex():
    vertices, triangles, _ = icosphere(0.05, 1)
    model = BubbleModel(vertices, triangles)
    assert len(model.rim) == 0
    model.estimate(np.zeros_like(vertices), 0.0)  # the direct estimate is fine
    with pytest.raises(ValueError, match=r"^boundary: .*no fixed"):
        model.estimate(np.zeros_like(vertices), 0.0, sparsity=1e-5)


@pytest.mark.parametrize("arguments, argument", [
    (dict(displacements=np.zeros((59, 3)), delta_p=0.0), "displacements"),
    (dict(displacements=np.full((60, 3), np.nan), delta_p=0.0), "displacements"),
    (dict(displacements=np.zeros((60, 3)), delta_p=float("inf")), "delta_p"),
    (dict(displacements=np.zeros((60, 3)), delta_p="10 hPa"), "delta_p"),
    (dict(displacements=np.zeros((60, 3)), delta_p=0.0, sparsity=-1.0), "sparsity"),
    (dict(displacements=np.zeros((60, 3)), delta_p=0.0, sparsity=1e-5, initial="previous"), "initial"),
])
def test_bad_estimate_arguments_are_named(mesh, arguments, argument):
    model = build(mesh)
    with pytest.raises(ValueError, match=rf"^{argument}:"):
        model.estimate(**arguments)


def test_estimate_from_another_model_is_not_a_warm_start(mesh):
    first, second = build(mesh), build(mesh)
    previous = first.estimate(np.zeros((60, 3)), 0.0, sparsity=1e-5)
    with pytest.raises(ValueError, match=r"^initial:"):
        second.estimate(np.zeros((60, 3)), 0.0, sparsity=1e-5, initial=previous)


def test_failed_validation_leaves_inputs_untouched(mesh):
    vertices, triangles, rim = mesh
    before = vertices.copy()
    with pytest.raises(ValueError):
        BubbleModel(vertices, triangles, rim, poisson=2.0)
    np.testing.assert_array_equal(vertices, before)

"""Lumped areas, normals, local frames, meshes and barycentric interpolation."""

import numpy as np
import pytest
import trimesh

from fem import BubbleModel, elliptic_dome, icosphere


def test_sphere_areas_and_normals():
    vertices, triangles, _ = icosphere(0.05, 4)
    model = BubbleModel(vertices, triangles)
    # Lumped areas partition the surface; the facetted area is just below 4 pi R^2.
    assert model.vertex_areas.sum() == pytest.approx(model.triangle_areas.sum(), rel=1e-12)
    assert model.vertex_areas.sum() == pytest.approx(4 * np.pi * 0.05**2, rel=2e-3)
    np.testing.assert_allclose(np.linalg.norm(model.vertex_normals, axis=1), 1.0)
    radial = vertices / 0.05
    assert np.einsum("ij,ij->i", model.vertex_normals, radial).min() > 0.999


def test_normals_point_out_whatever_the_winding():
    vertices, triangles, rim = elliptic_dome(200)
    upward = BubbleModel(vertices, triangles, rim)
    downward = BubbleModel(vertices, triangles[:, ::-1], rim)
    np.testing.assert_allclose(upward.vertex_normals, downward.vertex_normals, atol=1e-12)
    assert upward.vertex_normals[upward.interior, 2].min() > 0.0


def test_local_frames_are_orthonormal_and_right_handed():
    vertices, triangles, rim = elliptic_dome(200)
    frames = BubbleModel(vertices, triangles, rim).frames
    np.testing.assert_allclose(np.einsum("tij,tkj->tik", frames, frames), np.broadcast_to(np.eye(3), frames.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(frames), 1.0)


def test_dome_geometry():
    vertices, triangles, rim = elliptic_dome(390, semi_axes=(0.0575, 0.04), height=0.04, rim_z=0.054,
                                             centre=(0.04025, 0.0))
    assert len(vertices) == 390
    rho = np.hypot((vertices[rim, 0] - 0.04025) / 0.0575, vertices[rim, 1] / 0.04)
    np.testing.assert_allclose(rho, 1.0)
    np.testing.assert_allclose(vertices[rim, 2], 0.054)
    assert vertices[:, 2].max() == pytest.approx(0.054 + 0.04, abs=1e-3)
    np.testing.assert_array_equal(BubbleModel(vertices, triangles).rim, np.sort(rim))  # open edges = rim


def test_from_trimesh_matches_the_arrays():
    vertices, triangles, rim = elliptic_dome(120)
    mesh = trimesh.Trimesh(vertices, triangles, process=False)
    a = BubbleModel.from_trimesh(mesh, stiffness=700.0)
    b = BubbleModel(vertices, triangles, rim, stiffness=700.0)
    np.testing.assert_allclose(a.K.toarray(), b.K.toarray())
    np.testing.assert_array_equal(a.rim, b.rim)


def test_pressure_at_interpolates_linearly():
    vertices, triangles, rim = elliptic_dome(120)
    model = BubbleModel(vertices, triangles, rim)
    field = 100.0 + 3e4 * vertices[:, 0] - 2e4 * vertices[:, 1]  # linear in position, Pa
    rng = np.random.default_rng(0)
    ids = rng.integers(0, len(triangles), 50)
    weights = rng.dirichlet(np.ones(3), 50)
    points = np.einsum("pk,pkc->pc", weights, vertices[triangles[ids]])
    expected = 100.0 + 3e4 * points[:, 0] - 2e4 * points[:, 1]
    np.testing.assert_allclose(model.pressure_at(ids, weights, field), expected)
    with pytest.raises(ValueError, match="^barycentric:"):
        model.pressure_at(ids, weights * 2, field)
    with pytest.raises(ValueError, match="^triangle_ids:"):
        model.pressure_at(ids + len(triangles), weights, field)


def test_cached_arrays_are_read_only():
    vertices, triangles, rim = elliptic_dome(60)
    model = BubbleModel(vertices, triangles, rim)
    with pytest.raises(ValueError):
        model.vertex_areas[0] = 1.0

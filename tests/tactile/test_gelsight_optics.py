"""The optical model: symmetry of a straight press, marker motion under shear, twist and indentation."""

from dataclasses import replace

import cv2
import numpy as np
import pytest

from tactile.gelsight.geometry import PadGeometry
from tactile.gelsight.optics import OpticalConfig, Randomization, render, render_reference
from tactile.sim.gelsight_press import PressLoad, simulate_press
from tactile.sim.indenters import Indenter, Part

GEOMETRY = PadGeometry()
CLEAN = OpticalConfig(noise=0.0)
SPHERE = Indenter("sphere", (Part("sphere", (4e-3, 0, 0), (0, 0, 4e-3)),))


def cap(depth=0.6e-3, radius=4e-3, centre=(0.0, 0.0)):
    """(R, C) m: indentation of a spherical cap pressed ``depth`` into the gel."""
    xy = GEOMETRY.grid_xy() - centre
    return np.maximum(0.0, depth - (radius - np.sqrt(np.maximum(radius ** 2 - (xy ** 2).sum(-1), 0))))


def marker_centres(image):
    """(K, 2) pixel centroids (column, row) of the dark markers."""
    grey = image.astype(np.float32).mean(-1)
    dark = (grey < 0.6 * np.median(grey)).astype(np.uint8)
    count, _, stats, centres = cv2.connectedComponentsWithStats(dark)
    keep = (stats[1:, cv2.CC_STAT_AREA] >= 5) & (stats[1:, cv2.CC_STAT_AREA] <= 200)
    return centres[1:][keep]


def marker_motion(height_map, load):
    """Rest positions (K, 2) m (sensor frame) and displacements (K, 2) m of the matched markers."""
    rng = np.random.default_rng(0)
    rest = marker_centres(render_reference(GEOMETRY, CLEAN, rng))
    moved = marker_centres(render(height_map, load, GEOMETRY, CLEAN, rng))
    distance = np.linalg.norm(rest[:, None] - moved[None], axis=-1)
    nearest = distance.argmin(1)
    ok = distance[np.arange(len(rest)), nearest] < 8  # px, well under half the 25 px pitch
    position = GEOMETRY.pixel_to_sensor(rest[ok, 0], rest[ok, 1])
    return position, (moved[nearest[ok]] - rest[ok]) * GEOMETRY.metres_per_pixel


def test_straight_press_has_no_shear_and_a_symmetric_image():
    frame = simulate_press(SPHERE, PressLoad(normal=3.0), np.random.default_rng(0))
    assert np.abs(frame.wrench[:2]).max() < 1e-3 * abs(frame.wrench[2])
    rng = np.random.default_rng(0)
    matte = replace(CLEAN, specular=0.0)
    difference = (render(frame.height_map, frame.wrench, GEOMETRY, matte, rng).astype(float)
                  - render_reference(GEOMETRY, matte, rng)).sum(-1)
    # The three lights sit 120 degrees apart with equal gains, so the channel-summed diffuse
    # shading depends only on the normal's z component: a centred sphere gives a mirror-symmetric
    # grey difference (specular highlights have only the lights' 3-fold symmetry, so they are
    # off here). Markers on a grid that the image centre does not split evenly and the 8-bit
    # rounding leave about 6% asymmetry.
    norm = np.linalg.norm(difference)
    assert norm > 0
    for flipped in (difference[::-1], difference[:, ::-1]):
        assert np.linalg.norm(difference - flipped) < 0.1 * norm
    _, shift = marker_motion(frame.height_map, frame.wrench)
    assert np.linalg.norm(shift.mean(0)) < 2e-6  # m: no net marker translation


def test_indentation_pushes_markers_outward():
    position, shift = marker_motion(cap(), np.zeros(6))
    radial = np.sum(position * shift, axis=1) / np.maximum(np.linalg.norm(position, axis=1), 1e-9)
    near = np.linalg.norm(position, axis=1) < 4e-3
    assert radial[near].mean() > 0.5 * GEOMETRY.metres_per_pixel


@pytest.mark.parametrize("direction", [(1.0, 0.0), (0.0, -1.0), (-0.6, 0.8)])
def test_shear_moves_markers_in_the_shear_direction(direction):
    load = np.array([1.5 * direction[0], 1.5 * direction[1], -3.0, 0, 0, 0])
    position, shift = marker_motion(cap(), load)
    _, at_rest = marker_motion(cap(), np.array([0, 0, -3.0, 0, 0, 0]))
    mean = shift.mean(0) - at_rest.mean(0)
    assert np.linalg.norm(mean) > 0.5 * GEOMETRY.metres_per_pixel / 4
    assert mean @ np.array(direction) / np.linalg.norm(mean) > 0.95


@pytest.mark.parametrize("twist", [0.01, -0.01])
def test_twist_rotates_markers_about_the_contact(twist):
    position, shift = marker_motion(cap(), np.array([0, 0, -3.0, 0, 0, twist]))
    _, at_rest = marker_motion(cap(), np.array([0, 0, -3.0, 0, 0, 0]))
    curl = position[:, 0] * (shift - at_rest)[:, 1] - position[:, 1] * (shift - at_rest)[:, 0]  # (r x u)_z
    assert np.sign(curl.mean()) == np.sign(twist)
    assert np.abs(curl.mean()) > 1e-9  # m^2


def test_image_format_and_noise_come_from_the_generator():
    frame_map = cap()
    a = render(frame_map, np.zeros(6), GEOMETRY, OpticalConfig(), np.random.default_rng(5))
    b = render(frame_map, np.zeros(6), GEOMETRY, OpticalConfig(), np.random.default_rng(5))
    c = render(frame_map, np.zeros(6), GEOMETRY, OpticalConfig(), np.random.default_rng(6))
    assert a.shape == (240, 320, 3) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, b)
    assert np.abs(a.astype(int) - c).std() > 0.5


def test_randomization_is_seeded_and_stays_valid():
    first = Randomization().sample(OpticalConfig(), np.random.default_rng(1))
    again = Randomization().sample(OpticalConfig(), np.random.default_rng(1))
    assert first == again and first != OpticalConfig()
    assert all(0 <= channel <= 1 for channel in first.background)


def test_bad_inputs_name_the_argument():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="height_map"):
        render(np.zeros((7, 7)), np.zeros(6), GEOMETRY, CLEAN, rng)
    with pytest.raises(ValueError, match="height_map"):
        render(np.full(GEOMETRY.grid_shape, np.nan), np.zeros(6), GEOMETRY, CLEAN, rng)
    with pytest.raises(ValueError, match="load"):
        render(cap(), np.zeros(3), GEOMETRY, CLEAN, rng)
    with pytest.raises(ValueError, match="spread"):
        OpticalConfig(spread=-1.0)
    with pytest.raises(ValueError, match="noise"):
        OpticalConfig(noise=-1.0)

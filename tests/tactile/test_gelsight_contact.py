"""Contact region and points from images, and the dataset files."""

import json

import numpy as np
import pytest

from tactile.gelsight import dataset
from tactile.gelsight.contact import ContactConfig, contact_mask, iou, mask_points, surface_height, true_mask_image
from tactile.gelsight.geometry import PadGeometry
from tactile.gelsight.optics import OpticalConfig, render, render_reference
from tactile.sim.gelsight_press import PressLoad, simulate_press
from tactile.sim.indenters import Indenter, Part

GEOMETRY = PadGeometry()
SPHERE = Indenter("sphere", (Part("sphere", (5e-3, 0, 0), (0, 0, 5e-3)),))
BOX = Indenter("box", (Part("box", (3e-3, 2e-3, 2e-3), (0, 0, 2e-3)),))


@pytest.mark.parametrize("indenter", [SPHERE, BOX], ids=["sphere", "box"])
def test_mask_from_images_matches_the_simulator_mask(indenter):
    rng = np.random.default_rng(0)
    frame = simulate_press(indenter, PressLoad(3.0, position=(-3e-3, 2e-3)), rng)
    optics = OpticalConfig()
    image = render(frame.height_map, frame.wrench, GEOMETRY, optics, rng)
    reference = render_reference(GEOMETRY, optics, rng)
    truth = true_mask_image(frame.mask, GEOMETRY)
    # The elastomer spreads the deformation a little past the contact edge; on mid-size
    # contacts like these the detector's region is within a few pixels of the true one.
    assert iou(contact_mask(image, reference, GEOMETRY), truth) > 0.75


def _box_press(position, force):
    rng = np.random.default_rng(0)
    frame = simulate_press(BOX, PressLoad(force, position=position), rng)
    optics = OpticalConfig()
    image = render(frame.height_map, frame.wrench, GEOMETRY, optics, rng)
    return image, render_reference(GEOMETRY, optics, rng), true_mask_image(frame.mask, GEOMETRY)


@pytest.mark.parametrize("position", [(-9e-3, 0.0), (0.0, 6e-3)], ids=["left-edge", "top-edge"])
def test_flat_contact_cut_by_the_image_edge_is_filled(position):
    # A flat face leaves the gel flat inside the contact: only the rim changes colour, and
    # here the image edge cuts the rim open, so contour filling alone keeps only the rim.
    image, reference, truth = _box_press(position, 3.0)
    assert iou(contact_mask(image, reference, GEOMETRY), truth) > 0.8


def test_recovered_height_is_deeper_inside_the_contact():
    image, reference, truth = _box_press((-3e-3, 2e-3), 3.0)
    height = surface_height(image, reference)
    assert height.shape == GEOMETRY.image_shape
    inside, outside = np.median(height[truth]), np.median(height[~truth])
    assert inside > 0 and abs(outside) < 0.05 * inside


def test_detector_config_is_checked():
    with pytest.raises(ValueError, match="plateau_fraction"):
        ContactConfig(plateau_fraction=1.5)
    with pytest.raises(ValueError, match="rim_band"):
        ContactConfig(rim_band=0)
    with pytest.raises(ValueError, match="light_azimuth"):
        ContactConfig(light_azimuth=float("nan"))


def test_untouched_gel_has_no_contact():
    optics = OpticalConfig()
    rng = np.random.default_rng(1)
    first, second = render_reference(GEOMETRY, optics, rng), render_reference(GEOMETRY, optics, rng)
    assert not contact_mask(first, second, GEOMETRY).any()


def test_points_are_on_the_gel_inside_the_pad():
    rng = np.random.default_rng(2)
    frame = simulate_press(SPHERE, PressLoad(3.0), rng)
    optics = OpticalConfig()
    mask = contact_mask(render(frame.height_map, frame.wrench, GEOMETRY, optics, rng),
                        render_reference(GEOMETRY, optics, rng), GEOMETRY)
    points = mask_points(mask, GEOMETRY, 64, np.random.default_rng(3))
    assert points.shape == (64, 3)
    assert GEOMETRY.contains(points).all() and np.all(points[:, 2] == 0)
    np.testing.assert_allclose(points[:, :2].mean(0), 0, atol=0.5e-3)


def test_bad_images_are_rejected_by_name():
    good = np.zeros((240, 320, 3), np.uint8)
    with pytest.raises(ValueError, match="image: expected shape"):
        contact_mask(np.zeros((120, 160, 3), np.uint8), good)
    with pytest.raises(ValueError, match="image: expected dtype uint8"):
        contact_mask(good.astype(np.float32), good)
    with pytest.raises(ValueError, match="reference: expected a colour"):
        contact_mask(good, np.zeros((240, 320), np.uint8))
    with pytest.raises(ValueError, match="reference: missing"):
        contact_mask(good, None)


def test_dataset_round_trip_is_deterministic(tmp_path):
    config = dataset.DatasetConfig(samples=3, seed=4, indenters="held-out")
    arrays = dataset.generate(config, progress=False)
    again = dataset.generate(config, progress=False)
    np.testing.assert_array_equal(arrays["images"], again["images"])
    from tactile.sim.gelsight_pad import GelSightPadConfig
    dataset.save(tmp_path / "d", arrays, config, GelSightPadConfig(), OpticalConfig(), command="test")
    loaded = dataset.load(tmp_path / "d")
    assert len(loaded) == 3 and loaded.families == ("irregular",) * 3
    np.testing.assert_array_equal(loaded.wrenches, arrays["wrenches"])
    assert loaded.meta["config"]["seed"] == 4 and loaded.meta["format_version"] == dataset.FORMAT_VERSION
    assert np.all(loaded.wrenches[:, 2] < 0)  # every press pushes into the gel

    (tmp_path / "d" / "meta.json").write_text("{not json")
    with pytest.raises(ValueError, match="corrupt meta.json"):
        dataset.load(tmp_path / "d")
    (tmp_path / "d" / "meta.json").write_text(json.dumps({"kind": "other", "format_version": 1}))
    with pytest.raises(ValueError, match="data"):
        dataset.load(tmp_path / "d")
    with pytest.raises(ValueError, match="no meta.json"):
        dataset.load(tmp_path / "missing")
    with pytest.raises(ValueError, match="indenters"):
        dataset.DatasetConfig(samples=3, seed=0, indenters="all")

"""TactileReading: validation, immutability, frames."""

import numpy as np
import pytest

from tactile import TactileReading


def rotation_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def test_points_world_applies_the_pose():
    pose = np.eye(4)
    pose[:3, :3] = rotation_z(np.pi / 2)
    pose[:3, 3] = [1.0, 2.0, 3.0]
    reading = TactileReading("bubble", points=[[0.01, 0.0, 0.0]], wrench=np.zeros(6), pose=pose)
    np.testing.assert_allclose(reading.points_world(), [[1.0, 2.01, 3.0]])
    assert reading.in_contact


def test_no_points_means_no_contact():
    reading = TactileReading("gelsight_mini", points=np.zeros((0, 3)), wrench=np.zeros(6))
    assert not reading.in_contact
    assert reading.points_world().shape == (0, 3)


def test_reading_is_frozen_and_copies_its_inputs():
    points = np.ones((2, 3))
    reading = TactileReading("bubble", points=points, wrench=np.arange(6.0), pressure=[1.0, 2.0])
    points[0, 0] = 5.0
    assert reading.points[0, 0] == 1.0
    with pytest.raises(ValueError):
        reading.points[0, 0] = 3.0
    with pytest.raises(AttributeError):
        reading.sensor = "gelsight_mini"
    np.testing.assert_array_equal(reading.force, [0, 1, 2])
    np.testing.assert_array_equal(reading.torque, [3, 4, 5])


@pytest.mark.parametrize("arguments, argument", [
    (dict(sensor="digit"), "sensor"),
    (dict(points=np.zeros((3, 2))), "points"),
    (dict(points=[[np.nan, 0, 0]]), "points"),
    (dict(wrench=np.zeros(5)), "wrench"),
    (dict(pressure=[1.0, 2.0]), "pressure"),
    (dict(pose=np.diag([1.0, 1.0, -1.0, 1.0])), "pose"),
    (dict(pose=np.eye(3)), "pose"),
    (dict(timestamp=float("nan")), "timestamp"),
])
def test_bad_fields_are_named(arguments, argument):
    fields = dict(sensor="bubble", points=np.zeros((1, 3)), wrench=np.zeros(6))
    fields.update(arguments)
    with pytest.raises(ValueError, match=rf"^{argument}:"):
        TactileReading(**fields)

"""The simulated GelSight pad: its wrench against the applied load, its height map and points."""

import mujoco
import numpy as np
import pytest

from tactile.gelsight.geometry import PadGeometry
from tactile.sim.gelsight_pad import GelSightPad, GelSightPadConfig, attach_gelsight_pad, frame_from_height_map
from tactile.sim.gelsight_press import PressLoad, simulate_press
from tactile.sim.indenters import GRASP_FAMILIES, HELD_OUT_FAMILIES, TRAIN_FAMILIES, Part, random_indenter, Indenter

SPHERE = Indenter("sphere", (Part("sphere", (4e-3, 0, 0), (0, 0, 4e-3)),))


def test_flat_press_wrench_matches_applied_load():
    # At rest the contact force balances the load the press applies; the slide joints carry
    # no force along their axes, so the match is exact up to the residual dynamics (< 0.5%).
    frame = simulate_press(SPHERE, PressLoad(normal=3.0), np.random.default_rng(0))
    np.testing.assert_allclose(frame.wrench[:3], [0, 0, -3.0], atol=0.015)
    np.testing.assert_allclose(frame.wrench[3:], 0, atol=1e-4)


def test_offset_press_with_shear_and_twist_gives_the_moment_of_the_load():
    position, shear, twist, normal = (3e-3, -2e-3), (0.8, -0.4), 4e-3, 4.0
    frame = simulate_press(SPHERE, PressLoad(normal, shear, twist, position), np.random.default_rng(0))
    force = np.array([shear[0], shear[1], -normal])
    np.testing.assert_allclose(frame.wrench[:3], force, atol=0.02 * normal)
    # The contact sits at the indenter's (x, y), somewhere between the gel surface and the
    # deepest indentation h: T = r x F + twist, with the unknown depth moving Tx and Ty by
    # at most h * |shear| (Tz does not depend on it).
    r = np.array([position[0], position[1], 0.0])
    expected = np.cross(r, force) + [0, 0, twist]
    depth_bound = frame.height_map.max() * np.abs(shear).max()
    np.testing.assert_allclose(frame.wrench[3:5], expected[:2], atol=depth_bound + 1e-5)
    np.testing.assert_allclose(frame.wrench[5], expected[2], atol=0.02 * abs(expected[2]))


@pytest.mark.parametrize("family", TRAIN_FAMILIES + HELD_OUT_FAMILIES)
def test_every_family_indents_the_gel_under_its_centre(family):
    rng = np.random.default_rng(3)
    frame = simulate_press(random_indenter(family, rng), PressLoad(2.0, position=(2e-3, 1e-3)), rng)
    assert frame.mask.sum() > 0
    assert 0 < frame.height_map.max() < PadGeometry().gel_thickness
    xy = PadGeometry().grid_xy()[frame.mask]
    np.testing.assert_allclose(xy.mean(axis=0), [2e-3, 1e-3], atol=1.5e-3)


@pytest.mark.parametrize("family", GRASP_FAMILIES)
def test_grasp_families_press_a_wide_patch_that_carries_the_whole_load(family):
    # An object wider than the pad, gripped at 15 N: the contact covers a large share of the
    # pad (PickPlace's grasps press a median 34-36%, Lift's 21%), stays within the gel, and the
    # pad carries the applied load, shear included (the indenter sticks).
    rng = np.random.default_rng(5)
    load = PressLoad(15.0, shear=(2.0, -1.5), position=(1e-3, -1e-3))
    frame = simulate_press(random_indenter(family, rng), load, rng)
    assert frame.mask.mean() > 0.15
    assert 0 < frame.height_map.max() < PadGeometry().gel_thickness
    np.testing.assert_allclose(frame.wrench[:3], [2.0, -1.5, -15.0], atol=0.02 * 15.0)


def test_points_lie_inside_the_pad_and_are_deterministic():
    config = GelSightPadConfig()
    frames = [simulate_press(SPHERE, PressLoad(3.0), np.random.default_rng(7)) for _ in range(2)]
    assert frames[0].points.shape == (config.num_points, 3)
    assert config.geometry.contains(frames[0].points).all()
    np.testing.assert_array_equal(frames[0].points, frames[1].points)
    reading = frames[0].reading(timestamp=1.5)
    assert reading.sensor == "gelsight_mini" and reading.in_contact and reading.timestamp == 1.5


def test_deeper_press_indents_more():
    depths = [simulate_press(SPHERE, PressLoad(f), np.random.default_rng(0)).height_map.max() for f in (0.5, 2, 6)]
    assert depths[0] < depths[1] < depths[2]


def test_pad_on_a_rotated_finger_reports_in_its_own_frame():
    # Pad facing world +x (sensor z = world x); a ball pushed along -x presses it: in the
    # sensor frame the force points into the gel, -z.
    spec = mujoco.MjSpec()
    spec.option.gravity = [0, 0, 0]
    finger = spec.worldbody.add_body(name="finger", pos=[0.1, 0.2, 0.3])
    quat = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quat, [0, 1, 0], np.pi / 2)
    attach_gelsight_pad(finger, "left", pos=[0, 0, 0], quat=quat)
    ball = spec.worldbody.add_body(name="ball", pos=[0.1 + 3e-3 + 1e-4, 0.2, 0.3])
    ball.add_joint(type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0], damping=2.0)
    ball.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[3e-3, 0, 0], mass=0.02)
    model = spec.compile()
    data = mujoco.MjData(model)
    pad = GelSightPad(model, "left")
    for _ in range(200):
        data.qfrc_applied[0] = -2.0
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    reading = pad.read(data, np.random.default_rng(0))
    np.testing.assert_allclose(reading.wrench[:3], [0, 0, -2.0], atol=0.02)
    np.testing.assert_allclose(reading.pose[:3, 2], [1, 0, 0], atol=1e-9)
    world = reading.points_world()
    assert np.all(world[:, 0] < 0.1 + 1e-9) and np.all(np.abs(world[:, 1:] - [0.2, 0.3]).max(1) < 3e-3)


def test_bad_inputs_name_the_argument():
    config = GelSightPadConfig()
    with pytest.raises(ValueError, match="height_map"):
        frame_from_height_map(np.zeros((10, 10)), np.zeros(6), config, np.random.default_rng(0))
    with pytest.raises(ValueError, match="wrench"):
        frame_from_height_map(np.zeros(config.geometry.grid_shape), np.zeros(5), config, np.random.default_rng(0))
    with pytest.raises(ValueError, match="camera_distance"):
        GelSightPadConfig(camera_distance=0.001)
    with pytest.raises(ValueError, match="ray_stride"):
        PadGeometry(ray_stride=7)
    with pytest.raises(ValueError, match="family"):
        random_indenter("teapot", np.random.default_rng(0))
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    with pytest.raises(ValueError, match="name"):
        GelSightPad(model, "missing")


def _flat_punch(half_width):
    return Indenter("box", (Part("box", (half_width, half_width, 2e-3), (0, 0, 2e-3)),))


TAXELS = GelSightPadConfig(gel_model="taxels")
BOX_GEL = GelSightPadConfig(gel_model="box")


def test_taxel_gel_normal_force_follows_the_contact_area():
    # A discretised elastic layer: the same force spread over a face of 9 times the area
    # indents it far less (an ideal Winkler layer: 9 times less; the taxels just outside the
    # face's rim, pressed by its edges, take part of the load, so here about 3.5 times).
    small, large = (simulate_press(_flat_punch(h), PressLoad(2.0), np.random.default_rng(0), TAXELS)
                    for h in (1e-3, 3e-3))
    for frame in (small, large):
        np.testing.assert_allclose(frame.wrench[:3], [0, 0, -2.0], atol=0.01)
    assert large.height_map.max() < small.height_map.max() / 3
    # Same face, twice the force: about twice the depth (a linear layer).
    double = simulate_press(_flat_punch(3e-3), PressLoad(4.0), np.random.default_rng(0), TAXELS)
    assert 1.6 < double.height_map.max() / large.height_map.max() < 2.2
    # A sphere: force ~ depth**2 (area ~ depth), so four times the force doubles the depth.
    light, heavy = (simulate_press(SPHERE, PressLoad(f), np.random.default_rng(0), TAXELS) for f in (1.0, 4.0))
    assert 1.6 < heavy.height_map.max() / light.height_map.max() < 2.4


def test_box_gel_normal_force_ignores_the_contact_area():
    # The limitation that the taxel gel removes: on the single gel box a face of any size makes
    # the same four corner contacts, so the same force gives the same depth.
    small, large = (simulate_press(_flat_punch(h), PressLoad(2.0), np.random.default_rng(0), BOX_GEL)
                    for h in (1e-3, 3e-3))
    np.testing.assert_allclose(large.height_map.max(), small.height_map.max(), rtol=0.05)


@pytest.mark.parametrize("pad", [TAXELS, BOX_GEL], ids=["taxels", "box"])
def test_both_gels_hold_shear_and_twist(pad):
    # Sticking friction: shear of half the normal force and the largest twist of the datasets
    # come back as the pad's wrench (the indenter is at rest).
    normal = 3.0
    load = PressLoad(normal, (0.5 * normal * 0.8, -0.5 * normal * 0.6), 0.0018 * normal, (1e-3, 1e-3))
    frame = simulate_press(SPHERE, load, np.random.default_rng(0), pad)
    np.testing.assert_allclose(frame.wrench[:3], [load.shear[0], load.shear[1], -normal], atol=0.01 * normal)
    np.testing.assert_allclose(frame.wrench[5], load.twist + 1e-3 * (load.shear[1] - load.shear[0]),
                               rtol=0.08)


def test_taxels_collide_but_stay_out_of_the_height_map():
    spec = mujoco.MjSpec()
    attach_gelsight_pad(spec.worldbody, "pad", TAXELS)
    model = spec.compile()
    taxels = [i for i in range(model.ngeom) if model.geom(i).name.startswith("pad_taxel")]
    assert len(taxels) == len(TAXELS.taxel_centres()) > 1000
    assert model.geom("pad_gel").contype == 0 and model.geom("pad_gel").conaffinity == 0
    centres = TAXELS.taxel_centres()
    np.testing.assert_allclose(centres[:, 2] + TAXELS.taxel_radius, 0.0)
    width, height = TAXELS.geometry.size
    assert np.abs(centres[:, 0]).max() <= width / 2 and np.abs(centres[:, 1]).max() <= height / 2
    # A sphere pressed to a known depth: the rays see the indenter, not the taxels under it.
    frame = simulate_press(SPHERE, PressLoad(2.0), np.random.default_rng(0), TAXELS)
    x, y = TAXELS.geometry.grid_xy()[..., 0], TAXELS.geometry.grid_xy()[..., 1]
    depth = frame.height_map.max()
    inside = x**2 + y**2 < 0.5 * (2 * 4e-3 * depth - depth**2)
    expected = depth - (4e-3 - np.sqrt(16e-6 - (x**2 + y**2)[inside]))
    np.testing.assert_allclose(frame.height_map[inside], expected, atol=2e-5)


def test_bad_gel_parameters_name_the_argument():
    with pytest.raises(ValueError, match="gel_model"):
        GelSightPadConfig(gel_model="foam")
    with pytest.raises(ValueError, match="taxel_spacing"):
        GelSightPadConfig(gel_model="taxels", taxel_spacing=0.0)
    with pytest.raises(ValueError, match="taxel_spacing"):
        GelSightPadConfig(gel_model="taxels", taxel_spacing=3e-3, taxel_radius=2e-3)
    with pytest.raises(ValueError, match="taxel_radius"):
        GelSightPadConfig(gel_model="taxels", taxel_radius=5e-3)
    with pytest.raises(ValueError, match="taxel_solimp"):
        GelSightPadConfig(gel_model="taxels", taxel_solimp=(0.01, 0.01))


def test_presses_share_the_cached_pad_scene_without_leaking_between_them():
    # build_press_model copies one cached pad scene per configuration: a press after a press
    # with another indenter gives the same frame as the first, and the scene holds no indenter.
    from tactile.sim.gelsight_press import PressConfig, _pad_scene

    box = Indenter("box", (Part("box", (3e-3, 2e-3, 2e-3), (0, 0, 2e-3)),))
    first = simulate_press(SPHERE, PressLoad(2.0), np.random.default_rng(0), TAXELS)
    simulate_press(box, PressLoad(3.0), np.random.default_rng(0), TAXELS)
    again = simulate_press(SPHERE, PressLoad(2.0), np.random.default_rng(0), TAXELS)
    np.testing.assert_array_equal(first.wrench, again.wrench)
    np.testing.assert_array_equal(first.height_map, again.height_map)
    assert [body.name for body in _pad_scene(TAXELS, PressConfig()).bodies] == ["world", "pad"]


def test_bad_press_settings_name_the_field():
    from tactile.sim.gelsight_press import PressConfig

    for field, value in (("timestep", 0.0), ("mass", -0.01), ("duration", float("nan")), ("damping", -1.0),
                         ("gap", float("inf"))):
        with pytest.raises(ValueError, match=field):
            PressConfig(**{field: value})
    with pytest.raises(ValueError, match="ramp_time <= duration"):
        PressConfig(ramp_time=0.1, duration=0.05)

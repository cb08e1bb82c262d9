"""The GelSight tactile source (``tactile_source="gelsight"``): pad readings through the rendered
image, the contact detector and the wrench CNN, checked against the ray-cast oracle on a
scripted Lift episode."""

import re
import shutil
import subprocess
import sys
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

from policy.envs import env_id, scripted_policy
from policy.envs.base import STATE
from policy.envs.robot import RobotConfig, default_pad_config
from policy.rollout.episodes import PolicySpec
from tactile.gelsight.adjustment import GelSightAdjustment, save_adjustment
from tactile.gelsight.contact import iou, true_mask_image
from tactile.gelsight.optics import OpticalConfig, render_reference
from tactile.gelsight.pipeline import DEFAULT_CHECKPOINT, GelSightPipeline
from tactile.sim.gelsight_sensing import GelSightSensing

SEED = 0  # the scripted Lift grasp of seed 0 touches both pads from step 35 and succeeds at step 57
CONTACT_STEP = 35
PAD = default_pad_config()
GEOMETRY = PAD.geometry
# Readings holding every contact pixel (more points than the image has pixels), so that the test
# sees the detector's whole mask; the mask does not depend on how many points are drawn from it.
EVERY_PIXEL = RobotConfig(pad=replace(PAD, num_points=GEOMETRY.width_px * GEOMETRY.height_px))


def _pixel_mask(points: np.ndarray) -> np.ndarray:
    """(H, W) bool: the image pixels of (N, 3) m contact points on the gel plane (the inverse of
    ``PadGeometry.pixel_to_sensor``)."""
    mask = np.zeros(GEOMETRY.image_shape, dtype=bool)
    columns = np.rint(points[:, 0] / GEOMETRY.metres_per_pixel + GEOMETRY.width_px / 2 - 0.5).astype(int)
    rows = np.rint(points[:, 1] / GEOMETRY.metres_per_pixel + GEOMETRY.height_px / 2 - 0.5).astype(int)
    mask[rows, columns] = True
    return mask


def _centroid(mask: np.ndarray) -> np.ndarray:
    """(2,) m: mean x, y of an (H, W) pixel mask's pixels in the sensor frame."""
    rows, columns = np.nonzero(mask)
    return GEOMETRY.pixel_to_sensor(columns, rows).mean(axis=0)


@pytest.fixture(scope="module")
def episode():
    """The scripted Lift episode of ``SEED`` with the GelSight source and every contact pixel:
    per step after the reset, the observation, each pad's GelSight mask (from its points) and
    the mask of the indentation its image shows (above the contact threshold, at image pixels)
    and the mask of MuJoCo's geometric penetration (the oracle source the students learnt)."""
    env = gym.make(env_id("Lift"), tactile_source="gelsight", robot=EVERY_PIXEL)
    task = env.unwrapped
    policy = scripted_policy(env)
    obs, _ = env.reset(seed=SEED)
    steps, done = [], False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
        gelsight = [_pixel_mask(reading.points) for reading in task.readings]
        oracle = [true_mask_image(task._gelsight.height_map(i, task.data) > PAD.contact_threshold, GEOMETRY)
                  for i in range(len(task.pads))]
        geometric = [true_mask_image(pad.height_map(task.data) > PAD.contact_threshold, GEOMETRY) for pad in task.pads]
        steps.append((obs, gelsight, oracle, geometric))
    assert info["is_success"]
    return task, steps


def test_the_contact_region_is_the_oracles(episode):
    _, steps = episode
    frames = [(g, o) for _, gelsight, oracle, _ in steps for g, o in zip(gelsight, oracle) if o.any()]
    assert len(frames) >= 40  # both pads, from the first touch to the lift
    overlap = np.array([iou(g, o) for g, o in frames])
    free = np.array([iou(~g, ~o) for g, o in frames])
    precision = np.array([(g & o).sum() / g.sum() for g, o in frames])
    # The bulb's 28 mm sphere, indented as the taxel gel would be under MuJoCo's force, covers
    # 28-31% of the pad at the first touch and 48-49% once gripped at 15 N. Measured (seed 0):
    # IoU 0.940-0.953, precision 0.986-0.997 (the detector's mask lies inside the shown one,
    # shrunk at the rim by its erosion), IoU of the untouched regions 0.946-0.976.
    assert overlap.min() > 0.93
    assert precision.min() > 0.98
    assert free.min() > 0.9
    # Where the contact lies: the masks' centroids (m, sensor frame) agree to 0.2 mm (measured
    # 0.02-0.19 mm; the detector's lies 0.1-0.15 mm further along +y in the hold, its shading
    # rim being lopsided under the lights). The first touch is 0.85 mm off the pad's centre
    # along x, so a mirrored x axis would miss it by 1.7 mm.
    distance = np.array([np.linalg.norm(_centroid(g) - _centroid(o)) for g, o in frames])
    assert distance.max() < 0.3e-3
    for oracle in steps[CONTACT_STEP][2]:
        assert _centroid(oracle)[0] > 0.5e-3


def test_the_contact_region_is_centred_on_the_geometric_one_and_smaller(episode):
    # Against MuJoCo's penetration footprint, which the students were trained on: the gel's
    # region under the same force lies at the same place (centroids measured 0.12-0.65 mm apart,
    # seed 0) but covers about half of it (IoU 0.41-0.50), the box gel sinking deeper than the
    # taxel gel carrying the same force. This is the difference `docs/students.md` names as Lift's cost.
    _, steps = episode
    frames = [(g, m) for _, gelsight, _, geometric in steps for g, m in zip(gelsight, geometric) if g.any() and m.any()]
    assert len(frames) >= 40
    distance = np.array([np.linalg.norm(_centroid(g) - _centroid(m)) for g, m in frames])
    overlap = np.array([iou(g, m) for g, m in frames])
    assert distance.max() < 1e-3
    assert np.all((overlap > 0.35) & (overlap < 0.6))


def test_no_points_while_nothing_touches(episode):
    _, steps = episode
    before = steps[:CONTACT_STEP]
    assert all(obs["state"][STATE["pad_force"]].max() == 0 for obs, *_ in before)
    assert all(obs["tactile_mask"].sum() == 0 and not g.any() for obs, gelsight, *_ in before for g in gelsight)
    untouched = before[-1][0]["tactile_wrench"]
    # The untouched pads read their reference against itself (no rendering): the CNN's response
    # to a zero input, measured 0.013 N along z and 0.012 N across.
    assert np.abs(untouched[:, :3]).max() < 0.05
    # A rendered untouched frame, with its own sensor noise, reads the same: no contact points,
    # and a wrench within the noise's effect (measured over 30 frames: at most 0.063 N along z,
    # 0.022 N across, 0.3 mN*m).
    env = gym.make(env_id("Lift"), tactile_source="gelsight")
    env.reset(seed=SEED)
    sensing, data = env.unwrapped._gelsight, env.unwrapped.data
    rng = np.random.default_rng(1)
    for _ in range(8):
        for pad in (0, 1):
            reading = sensing.read(pad, data, rng)
            assert len(reading.points) == 0
            np.testing.assert_allclose(reading.wrench, untouched[pad], atol=0.12)


def test_the_normal_force_agrees_with_the_simulators(episode):
    _, steps = episode
    force = np.array([obs["state"][STATE["pad_force"]] for obs, *_ in steps])  # (T, 2) N, the simulator's
    cnn = np.array([obs["tactile_wrench"][:, 2] for obs, *_ in steps])  # (T, 2) N, on the pad: -z presses
    pressed = force > 0.5
    assert pressed.sum() >= 40
    assert np.all(cnn[pressed] < 0)
    # Held at the gripper's full force (15 N) the CNN reads 0.92-0.95 of it, at the first touch
    # (5.5 and 6.5 N) 6.2 and 7.2 N: the image shows the taxel gel's indentation under MuJoCo's
    # force, which is what the CNN learnt, though 15 N lies beyond its training presses (0.3-6 N).
    hold = force > 0.95 * force.max()
    ratio = -cnn[hold] / force[hold]
    assert hold.sum() >= 20
    assert np.all((ratio > 0.8) & (ratio < 1.2))
    # MuJoCo's own penetration of the box gel (about 7 N per mm on this bulb) shows the CNN a
    # grasp deeper than the taxel gel's at that force: it read 22-24 N there (1.48-1.61x).
    task, _ = episode
    penetration = GelSightSensing(task.pads, indentation="penetration")
    penetration.capture_references(np.random.default_rng(0))
    for pad in range(len(task.pads)):
        read = -penetration.read(pad, task.data, np.random.default_rng(1)).wrench[2]
        assert read > 1.3 * task.pads[pad].wrench(task.data)[2] * -1.0


def test_the_wrench_is_the_cnns_on_the_pads_image(episode):
    task, steps = episode
    # The grasp's last state read again with other sensor noise: the same wrench to within the
    # noise's effect (measured: at most 0.05 N), and exactly the pipeline's reading of the pad's
    # rendered image (how near that is to the simulator's force: the test above).
    rng = np.random.default_rng(3)
    sensing = task._gelsight
    for pad, reading in enumerate(task.readings):
        again = sensing.read(pad, task.data, rng)
        np.testing.assert_allclose(again.wrench[:3], reading.wrench[:3], atol=0.5)
        first, second = np.random.default_rng(4), np.random.default_rng(4)
        image = sensing.image(pad, task.data, second)
        expected = sensing.pipeline.read(image, sensing.references[pad], second).wrench
        np.testing.assert_array_equal(sensing.read(pad, task.data, first).wrench, expected)
    # An untouched pad reads the shipped CNN's response to an image equal to its reference.
    pipeline = GelSightPipeline.from_files(geometry=GEOMETRY)
    reference = render_reference(GEOMETRY, OpticalConfig(), np.random.default_rng(7))
    expected = pipeline.read(reference, reference, np.random.default_rng(0)).wrench
    np.testing.assert_allclose(steps[0][0]["tactile_wrench"], [expected, expected], rtol=1e-6, atol=1e-9)


def _observations(env, policy, steps: int) -> list[dict]:
    obs, _ = env.reset(seed=SEED)
    out = [obs]
    for _ in range(steps):
        obs, *_ = env.step(policy(obs))
        out.append(obs)
    return out


def test_a_seed_fixes_the_observations_and_the_state_stays_the_simulators():
    steps = CONTACT_STEP + 3
    first = gym.make(env_id("Lift"), tactile_source="gelsight")
    policy = scripted_policy(first)
    runs = [_observations(first, policy, steps),
            _observations(gym.make(env_id("Lift"), tactile_source="gelsight"), policy, steps)]
    oracle = _observations(gym.make(env_id("Lift")), policy, steps)
    touched = 0
    for a, b, o in zip(*runs, oracle):
        assert a.keys() == b.keys() == o.keys() and first.observation_space.contains(a)
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        np.testing.assert_array_equal(a["state"], o["state"])  # pad forces (the teachers') included
        counts = a["tactile_mask"].sum(axis=1)
        assert np.all(counts <= PAD.num_points)
        touched += int(counts.min() == PAD.num_points)
    assert touched == 3  # the three steps after the first touch, each pad its full 64 points
    for reading in first.unwrapped.readings:  # the last step's: points on the gel plane, sensor frame
        assert len(reading.points) == PAD.num_points
        assert np.all(GEOMETRY.contains(reading.points)) and np.all(reading.points[:, 2] == 0)


@pytest.mark.parametrize("source", ["GelSight", "", "sim", None, 1])
def test_an_unknown_tactile_source_is_rejected(source):
    with pytest.raises(ValueError, match=f"tactile_source: .*got {re.escape(repr(source))}"):
        gym.make(env_id("Lift"), tactile_source=source)


def test_the_state_mode_rejects_the_gelsight_source():
    with pytest.raises(ValueError, match="tactile_source: 'gelsight' needs obs_mode='full'"):
        gym.make(env_id("Lift"), obs_mode="state", tactile_source="gelsight")
    gym.make(env_id("Lift"), obs_mode="state", tactile_source="oracle")


def test_the_oracle_source_does_not_import_torch():
    script = ("import sys, gymnasium as gym\n"
              "from policy.envs import env_id\n"
              "env = gym.make(env_id('Lift'))\n"
              "env.reset(seed=0)\n"
              "env.step(env.action_space.sample())\n"
              "assert 'torch' not in sys.modules\n")
    subprocess.run([sys.executable, "-c", script], check=True)


def test_another_wrench_cnn_folder_reads_the_pads(tmp_path):
    # The shipped CNN with its adjustment's bias moved by `shift`: every wrench the pads read
    # moves by exactly `shift` (the adjustment is affine, and the same seed gives the same images).
    shipped = GelSightPipeline.from_files()
    shift = np.array([0.5, -0.25, -2.0, 1e-3, -2e-3, 3e-3])
    save_adjustment(tmp_path / "adjustment.json", GelSightAdjustment(shipped.adjustment.matrix,
                                                                      shipped.adjustment.bias + shift))
    shutil.copy(DEFAULT_CHECKPOINT, tmp_path / "wrench_cnn.pt")
    default, _ = gym.make(env_id("Lift"), tactile_source="gelsight").reset(seed=SEED)
    moved, _ = gym.make(env_id("Lift"), tactile_source="gelsight", gelsight_model=tmp_path).reset(seed=SEED)
    np.testing.assert_allclose(moved["tactile_wrench"] - default["tactile_wrench"], [shift, shift], atol=1e-9)
    np.testing.assert_array_equal(moved["tactile_points"], default["tactile_points"])


def test_a_wrench_cnn_folder_is_checked_before_any_episode(tmp_path):
    (tmp_path / "wrench_cnn.pt").write_bytes(DEFAULT_CHECKPOINT.read_bytes())
    with pytest.raises(ValueError, match="gelsight_model: .* lacks adjustment.json"):
        gym.make(env_id("Lift"), tactile_source="gelsight", gelsight_model=tmp_path)
    with pytest.raises(ValueError, match="gelsight_model: only the 'gelsight' tactile source"):
        gym.make(env_id("Lift"), gelsight_model=DEFAULT_CHECKPOINT.parent)
    with pytest.raises(ValueError, match="gelsight_model: .* lacks adjustment.json"):
        PolicySpec("data/policies/Lift/student", tactile_source="gelsight", gelsight_model=str(tmp_path)).environment()

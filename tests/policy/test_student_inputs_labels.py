"""What the student sees and how VTA's labels are made: TCP-relative points, empty slots zeroed,
pad forces from the readings, the hindsight label carried along the grasped body's motion,
and the AUROC against a brute-force pair count."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from policy.envs.base import STATE, STATE_DIM
from policy.learn.vta import auroc, point_metrics
from policy.student.inputs import (FORCE_SCALE, POINT_SCALE, TABLE_CLEARANCE, downsampled_mask, point_features,
                                   proprioception, student_cloud, student_inputs, without_touch)
from policy.student.labels import contact_labels, hindsight_labels, quaternion_matrices


def observation(n=6):
    rng = np.random.default_rng(0)
    proprio = rng.normal(size=21)
    proprio[STATE["tcp_pos"]] = [0.5, 0.1, 0.2]
    mask = np.array([1, 1, 1, 1, 0, 1][:n], dtype=np.int8)
    features = np.array([[1, 0], [1, 0], [1, 0], [0, 1], [0, 0], [0, 1]][:n], dtype=np.float32)
    wrench = np.zeros((2, 6))
    wrench[:, 2] = [-4.0, 3.0]  # the left pad pressed (force into the pad is -z), the right pulled
    return {"cloud": rng.normal(size=(n, 3)), "cloud_mask": mask, "cloud_features": features,
            "proprio": proprio, "tactile_wrench": wrench}


def test_points_are_tcp_relative_and_empty_slots_are_zero():
    obs = observation()
    inputs = student_inputs(obs)
    expected = (obs["cloud"] - [0.5, 0.1, 0.2]) / POINT_SCALE
    np.testing.assert_allclose(inputs["points"][obs["cloud_mask"] == 1], expected[obs["cloud_mask"] == 1], rtol=1e-6)
    np.testing.assert_array_equal(inputs["points"][4], 0.0)
    np.testing.assert_array_equal(inputs["features"][4], 0.0)
    # [affordance, tactile, visual]: 1 without a VTA on real points
    np.testing.assert_array_equal(inputs["features"][[0, 3]], [[1, 0, 1], [1, 1, 0]])
    with_vta = point_features(obs, np.full(6, 0.25))
    np.testing.assert_array_equal(with_vta[:, 0], [0.25, 0.25, 0.25, 0.25, 0.0, 0.25])


def test_proprioception_carries_the_pads_normal_forces():
    proprio = proprioception(observation())
    assert proprio.shape == (23,)
    np.testing.assert_allclose(proprio[-2:], [4.0 / FORCE_SCALE, 0.0])


def test_ablations_hide_the_modality_or_the_touch():
    obs = observation()
    blind = student_inputs(obs, modality_flags=False)["features"]
    np.testing.assert_array_equal(blind[[0, 3, 4, 5]], [[1, 0, 1], [1, 0, 1], [0, 0, 0], [1, 0, 1]])
    vision = without_touch(obs)
    np.testing.assert_array_equal(vision["cloud_mask"], [1, 1, 1, 0, 0, 0])  # the two tactile rows are gone
    np.testing.assert_array_equal(proprioception(vision)[-2:], 0.0)
    np.testing.assert_array_equal(obs["cloud_mask"], [1, 1, 1, 1, 0, 1])  # the observation itself is untouched
    inputs = student_inputs(vision)
    np.testing.assert_array_equal(inputs["points"][[3, 5]], 0.0)
    np.testing.assert_array_equal(inputs["features"][[3, 5]], 0.0)


def test_affordance_must_match_the_cloud():
    with pytest.raises(ValueError, match="affordance"):
        point_features(observation(), np.ones(5))


def test_student_clouds_drop_the_table_and_downsample():
    cpu = student_cloud()
    assert (cpu.num_points, cpu.num_tactile, cpu.crop_low[2]) == (640, 128, TABLE_CLEARANCE)
    ds = student_cloud(640, downsample=4)
    assert (ds.num_points, ds.num_tactile, ds.width) == (160, 32, cpu.width)
    paper = student_cloud(8192)
    assert paper.width * paper.height > 7.9 * cpu.width * cpu.height
    for bad in (100, 640.0, True):
        with pytest.raises(ValueError, match="points"):
            student_cloud(bad)
    with pytest.raises(ValueError, match="downsample"):
        student_cloud(640, downsample=0)


def test_a_downsampled_mask_holds_what_the_sparse_cloud_holds():
    """640 rows (512 camera, 64 slots per pad) thinned 4x: 128 camera rows as the DS cloud draws
    them (uniformly, each row a quarter of the time), and per pad at most its 16 slots' worth of
    real contacts, only ever real ones."""
    mask = np.ones((2000, 640), bool)
    mask[:, 512 + 40:576] = False  # pad 0 touches at 40 points
    mask[:, 576 + 10:] = False  # pad 1 at 10
    kept = downsampled_mask(mask, 4, np.random.default_rng(0))
    sparse = student_cloud(640, 4)
    assert np.all(kept[:, :512].sum(1) == sparse.num_points - sparse.num_tactile)
    assert np.all(kept[:, 512:576].sum(1) == sparse.num_tactile // 2) and np.all(kept[:, 576:].sum(1) == 10)
    assert not np.any(kept & ~mask)
    np.testing.assert_allclose(kept[:, :512].mean(0), 0.25, atol=0.05)  # 2000 draws: 5 sigma
    assert np.array_equal(downsampled_mask(mask, 1, np.random.default_rng(1)), mask)
    with pytest.raises(ValueError, match="mask"):
        downsampled_mask(np.ones(100, bool), 4, np.random.default_rng(0))


def test_quaternion_matrices_match_scipy():
    quats = Rotation.random(20, random_state=1).as_quat()  # (x, y, z, w)
    wxyz = np.roll(quats, 1, axis=1)
    np.testing.assert_allclose(quaternion_matrices(wxyz), Rotation.from_quat(quats).as_matrix(), atol=1e-12)


def synthetic_episode():
    """A body that turns and rises; the pads touch it at two body-frame spots from step 3 on."""
    steps, n_camera = 6, 50
    rng = np.random.default_rng(4)
    spots = np.array([[0.03, 0.0, 0.0], [-0.03, 0.0, 0.0]])
    states = np.zeros((steps, STATE_DIM))
    clouds = np.zeros((steps, n_camera + 2, 3))
    one_hot = np.zeros((steps, n_camera + 2, 2))
    mask = np.ones((steps, n_camera + 2), dtype=bool)
    one_hot[:, :n_camera, 0] = 1
    near = []
    for t in range(steps):
        rotation = Rotation.from_euler("z", 0.3 * t)
        origin = np.array([0.5, 0.0, 0.02 * t])
        states[t, STATE["object_pos"]] = origin
        states[t, STATE["object_quat"]] = np.roll(rotation.as_quat(), 1)
        world_spots = rotation.apply(spots) + origin
        camera = rng.uniform([0.3, -0.2, 0.0], [0.7, 0.2, 0.2], (n_camera, 3))
        camera[0] = world_spots[0] + [0.004, 0, 0]  # within the 1 cm radius
        camera[1] = world_spots[1] + [0, 0.015, 0]  # outside it
        near.append(camera[0])
        clouds[t, :n_camera] = camera
        if t >= 3:
            states[t, STATE["pad_force"]] = 2.0
            clouds[t, n_camera:] = world_spots
            one_hot[t, n_camera:, 1] = 1
        else:
            mask[t, n_camera:] = False
    return clouds, one_hot, mask, states


def test_hindsight_labels_follow_the_body_back_to_before_touch():
    clouds, one_hot, mask, states = synthetic_episode()
    labels = hindsight_labels(clouds, one_hot, mask, states, radius=0.01)
    distance_to_spots = []
    for t in range(len(clouds)):
        rotation = Rotation.from_quat(np.roll(states[t, STATE["object_quat"]], -1))
        spots = rotation.apply([[0.03, 0, 0], [-0.03, 0, 0]]) + states[t, STATE["object_pos"]]
        distance_to_spots.append(np.linalg.norm(clouds[t, :50, None] - spots[None], axis=2).min(axis=1))
    expected = np.array(distance_to_spots) <= 0.01
    np.testing.assert_array_equal(labels[:, :50] > 0, expected)
    assert labels[:3, 0].all() and not labels[:, 1].any()  # before touch too; 1.5 cm is out
    np.testing.assert_array_equal(labels[3:, 50:], 1.0)  # tactile points in contact
    np.testing.assert_array_equal(labels[:3, 50:], 0.0)  # empty slots


def test_contact_labels_mark_only_real_tactile_points():
    clouds, one_hot, mask, states = synthetic_episode()
    labels = contact_labels(one_hot, mask)
    assert labels[:, :50].sum() == 0 and labels[3:, 50:].all() and not labels[:3].any()


def test_no_grasp_leaves_only_contact_labels():
    clouds, one_hot, mask, states = synthetic_episode()
    states[:, STATE["pad_force"]] = 0.0  # the pads never pressed together
    np.testing.assert_array_equal(hindsight_labels(clouds, one_hot, mask, states), contact_labels(one_hot, mask))


def test_auroc_is_the_share_of_correctly_ordered_pairs():
    rng = np.random.default_rng(0)
    labels = rng.random(300) < 0.2
    scores = np.round(rng.random(300) + 0.5 * labels, 1)  # ties on purpose
    positive, negative = scores[labels], scores[~labels]
    pairs = (positive[:, None] > negative[None]).mean() + 0.5 * (positive[:, None] == negative[None]).mean()
    assert auroc(scores, labels) == pytest.approx(pairs, abs=1e-12)
    assert np.isnan(auroc(scores, np.zeros(300)))


def test_precision_and_recall_at_one_half():
    metrics = point_metrics(np.array([0.9, 0.6, 0.4, 0.2, 0.7]), np.array([1, 0, 1, 0, 1]))
    assert metrics["precision"] == pytest.approx(2 / 3) and metrics["recall"] == pytest.approx(2 / 3)
    assert metrics["positives"] == 3 and metrics["points"] == 5

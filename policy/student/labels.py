"""Affordance labels for VTA: the TARS contact label and a hindsight label that works before touch.

``contact``: the TARS code's label. A tactile point in contact is 1, every camera point (and
every empty slot) 0. It says where the pads touch *now*, so on a frame without contact every
label is 0.

``hindsight``: from a successful teacher episode, every pad contact point of the grasp (the
steps where both pads press on something) is carried into the frame of the grasped body (the
object, or the drawer or door handle) with that step's pose. At every step of the episode,
before touch included, those points are carried back with the body's pose of that step, and a
camera point within ``radius`` of any of them is labelled 1: the places the teacher's pads will
touch (or touched). Tactile points in contact are 1 as in the contact label.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from policy.envs.base import CONTACT_FORCE, STATE

HINDSIGHT_RADIUS = 0.01  # m
MAX_TOUCH_POINTS = 512  # body-frame touch points kept per episode (a random subset)


def quaternion_matrices(quaternions: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotation matrices of unit quaternions (T, 4), MuJoCo's order ``(w, x, y, z)``."""
    q = np.asarray(quaternions, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], axis=1)


def contact_labels(features: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(T, N) float32: 1 on real tactile points, else 0; ``features`` (T, N, 2) one-hot
    [visual, tactile], ``mask`` (T, N) bool."""
    return ((np.asarray(features)[..., 1] > 0.5) & np.asarray(mask, dtype=bool)).astype(np.float32)


def touch_points(clouds: np.ndarray, features: np.ndarray, mask: np.ndarray, states: np.ndarray,
                 rng: np.random.Generator) -> np.ndarray:
    """(M, 3) m: the grasp's pad contact points in the grasped body's frame.

    Args:
        clouds: (T, N, 3) m world-frame clouds of one episode; features (T, N, 2); mask (T, N).
        states: (T, STATE_DIM) privileged states of the same steps (body pose, pad forces).
        rng: picks at most ``MAX_TOUCH_POINTS`` of them.

    Returns an empty (0, 3) array if both pads never pressed at once.
    """
    tactile = contact_labels(features, mask) > 0
    gripping = np.all(states[:, STATE["pad_force"]] > CONTACT_FORCE, axis=1) & tactile.any(axis=1)
    rotations = quaternion_matrices(states[:, STATE["object_quat"]])
    origins = states[:, STATE["object_pos"]]
    local = [(clouds[t][tactile[t]] - origins[t]) @ rotations[t] for t in np.flatnonzero(gripping)]
    if not local:
        return np.zeros((0, 3))
    local = np.concatenate(local)
    if len(local) > MAX_TOUCH_POINTS:
        local = local[rng.choice(len(local), MAX_TOUCH_POINTS, replace=False)]
    return local


def hindsight_labels(clouds: np.ndarray, features: np.ndarray, mask: np.ndarray, states: np.ndarray,
                     radius: float = HINDSIGHT_RADIUS, rng: np.random.Generator | None = None) -> np.ndarray:
    """(T, N) float32 hindsight labels of one successful episode's frames (see the module
    docstring); arguments as `touch_points`, ``radius`` m."""
    if not radius > 0:
        raise ValueError(f"radius: expected a positive distance in m, got {radius!r}")
    rng = rng or np.random.default_rng(0)
    labels = contact_labels(features, mask)
    touch = touch_points(clouds, features, mask, states, rng)
    if not len(touch):
        return labels
    rotations = quaternion_matrices(states[:, STATE["object_quat"]])
    origins = states[:, STATE["object_pos"]]
    camera = (np.asarray(features)[..., 0] > 0.5) & np.asarray(mask, dtype=bool)
    for t in range(len(clouds)):
        tree = cKDTree(touch @ rotations[t].T + origins[t])
        distance, _ = tree.query(clouds[t][camera[t]], k=1, distance_upper_bound=radius)
        labels[t][np.flatnonzero(camera[t])[np.isfinite(distance)]] = 1.0
    return labels

"""What the student sees, turned into network inputs: the cloud, point features, proprioception.

The student never reads the privileged ``state``. It reads the visuo-tactile cloud (camera
points above the table plus the two pads' contact points), the robot's proprioception and the
normal force each GelSight pad measures (its ``tactile_wrench``), as a real robot would.

Clouds. `student_cloud` builds the student's camera cloud from its total row count: the CPU
default ``CPU_POINTS`` (512 camera points + 128 tactile slots, as Robot Synesthesia) or the
paper's ``PAPER_POINTS`` (8192 with 128 tactile; above ``DENSE_CAMERA_FROM`` points the camera
casts 8x the rays, 384 x 288, which see about 8,000 points above the table in Lift, the cloud's
camera share; the default camera sees about 1,000). Both drop the table plane (points
below ``TABLE_CLEARANCE``), as the TARS code keeps only points above its table: on the full crop
the table takes 75-85% of the camera points and the object 0.5-0.7%. ``downsample`` is the "DS"
test: the same camera and policy with 4x fewer points and tactile slots.

Ablations (the paper's baselines, `policy.experiments.methods`): ``modality_flags=False`` gives
every real point the visual one-hot (the network cannot tell touch from sight), and
`without_touch` removes the pads' contact points from the cloud and their forces from the
proprioception (vision only).

Coordinates. Points enter the networks relative to the measured TCP and divided by
``POINT_SCALE``: the policy acts in the gripper's neighbourhood, and relative coordinates let one
grasp generalise over placements.
"""

from __future__ import annotations

import numpy as np

from policy.envs.base import STATE
from policy.envs.cloud import CloudConfig

TABLE_CLEARANCE = 0.005  # m, camera points below this height (the table top is z = 0) are dropped
POINT_SCALE = 0.25  # m, network xyz = (point - TCP) / POINT_SCALE
FORCE_SCALE = 10.0  # N, pad normal forces enter the proprioception divided by this
PROPRIO_DIM = 21 + 2  # the env's ``proprio`` and the two pads' normal forces
CPU_POINTS = 640
PAPER_POINTS = 8192
TACTILE_SLOTS = 128
DS_FACTOR = 4  # the DS test's cloud: 4x fewer camera rows and tactile slots
DENSE_CAMERA_FROM = 2048  # points


def student_cloud(points: int = CPU_POINTS, downsample: int = 1) -> CloudConfig:
    """The student's cloud of ``points`` rows (``TACTILE_SLOTS`` of them tactile), read from a
    camera that drops the table, with ``downsample`` times fewer rows and tactile slots."""
    if isinstance(points, bool) or not isinstance(points, int) or points <= TACTILE_SLOTS:
        raise ValueError(f"points: expected an integer above the {TACTILE_SLOTS} tactile slots, got {points!r}")
    if isinstance(downsample, bool) or not isinstance(downsample, int) or downsample < 1:
        raise ValueError(f"downsample: expected a positive integer factor, got {downsample!r}")
    camera = {"width": 384, "height": 288} if points > DENSE_CAMERA_FROM else {}
    tactile = 2 * max(1, TACTILE_SLOTS // (2 * downsample))
    return CloudConfig(num_points=max(points // downsample, tactile + 1), num_tactile=tactile,
                       crop_low=(0.15, -0.5, TABLE_CLEARANCE), **camera)


def downsampled_mask(mask: np.ndarray, downsample: int, rng: np.random.Generator) -> np.ndarray:
    """(..., N) bool: the rows of student clouds (``mask`` (..., N) bool, `student_cloud`'s layout:
    camera rows, then ``TACTILE_SLOTS / 2`` slots per pad) that a cloud of ``downsample`` times
    fewer rows would hold: a random ``1 / downsample`` share of the camera rows and, per pad, at
    most its ``TACTILE_SLOTS / (2 downsample)`` slots' worth of its real contact points, drawn
    without replacement as the environment draws them. Training on such rows prepares a policy
    for the DS test's sparser cloud."""
    mask = np.asarray(mask, dtype=bool)
    rows = mask.shape[-1] if mask.ndim else 0
    if rows <= TACTILE_SLOTS:
        raise ValueError(f"mask: expected (..., N) bool with N above the {TACTILE_SLOTS} tactile slots, "
                         f"got shape {mask.shape}")
    sparse = student_cloud(rows, downsample)
    camera, per_pad = rows - TACTILE_SLOTS, TACTILE_SLOTS // 2
    segments = [(0, camera, sparse.num_points - sparse.num_tactile)]
    segments += [(camera + k * per_pad, camera + (k + 1) * per_pad, sparse.num_tactile // 2) for k in range(2)]
    scores = np.where(mask, rng.random(mask.shape), np.inf)  # an empty row is never drawn
    kept = np.zeros_like(mask)
    for start, stop, keep in segments:
        ranks = np.argsort(np.argsort(scores[..., start:stop], axis=-1), axis=-1)
        kept[..., start:stop] = (ranks < keep) & mask[..., start:stop]
    return kept


def thinned_observation(observation: dict, downsample: int, rng: np.random.Generator) -> dict:
    """``observation`` (a student cloud's, full mode) as a cloud of ``downsample`` times fewer rows
    shows it: the same arrays, with ``cloud_mask`` keeping only the rows `downsampled_mask` draws
    (the inputs then empty the others). A thinned full cloud is the DS test's cloud in
    distribution: both are uniform draws of the camera's points, and of each pad's contacts."""
    kept = downsampled_mask(observation["cloud_mask"], downsample, rng)
    return {**observation, "cloud_mask": kept.astype(np.int8)}


def pad_normal_forces(observation: dict) -> np.ndarray:
    """(2,) N, the normal force each pad's reading measures (its wrench presses into the pad: -F_z)."""
    return np.maximum(0.0, -np.asarray(observation["tactile_wrench"])[:, 2])


def proprioception(observation: dict) -> np.ndarray:
    """(PROPRIO_DIM,) float32: the env's ``proprio`` and the two pads' normal forces / FORCE_SCALE."""
    return np.concatenate([observation["proprio"], pad_normal_forces(observation) / FORCE_SCALE]).astype(np.float32)


def tcp_relative_points(cloud: np.ndarray, tcp: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(..., N, 3) float32 network xyz: ``cloud`` (..., N, 3) m relative to ``tcp`` (..., 3) m,
    divided by POINT_SCALE; 0 where ``mask`` (..., N) is False."""
    points = (np.asarray(cloud) - np.asarray(tcp)[..., None, :]) / POINT_SCALE
    return np.where(np.asarray(mask, dtype=bool)[..., None], points, 0.0).astype(np.float32)


def normalised_points(observation: dict) -> np.ndarray:
    """(N, 3) float32: one observation's cloud as the networks read it (`tcp_relative_points`)."""
    return tcp_relative_points(observation["cloud"], np.asarray(observation["proprio"])[STATE["tcp_pos"]],
                               observation["cloud_mask"])


AUXILIARY_DIM = 6  # auxiliary targets: the object's and the goal's positions relative to the TCP


def auxiliary_targets(observation: dict) -> np.ndarray:
    """(AUXILIARY_DIM,) float32 privileged targets of the student's auxiliary head (training
    only): object - TCP and goal - TCP positions from the ``state``, divided by POINT_SCALE."""
    state = np.asarray(observation["state"])
    tcp = state[STATE["tcp_pos"]]
    return (np.concatenate([state[STATE["object_pos"]] - tcp, state[STATE["goal"]] - tcp]) / POINT_SCALE
            ).astype(np.float32)


def without_touch(observation: dict) -> dict:
    """``observation`` as a vision-only robot would have it: the cloud's tactile rows masked out
    (empty slots) and the pads' wrenches zero."""
    tactile_rows = np.asarray(observation["cloud_features"])[:, 1] > 0
    mask = np.asarray(observation["cloud_mask"], dtype=bool) & ~tactile_rows
    return {**observation, "cloud_mask": mask.astype(np.int8),
            "tactile_wrench": np.zeros_like(np.asarray(observation["tactile_wrench"], dtype=float))}


def point_features(observation: dict, affordance: np.ndarray | None = None, modality_flags: bool = True) -> np.ndarray:
    """(N, 3) float32 ``[affordance, tactile, visual]``; the affordance is 1 on every real point
    without a VTA (as in the TARS code); without ``modality_flags`` every real point reads as
    visual ``[., 0, 1]``; all three are 0 on empty slots."""
    mask = np.asarray(observation["cloud_mask"], dtype=bool)
    one_hot = np.asarray(observation["cloud_features"], dtype=np.float32)  # [visual, tactile]
    if not modality_flags:
        one_hot = np.tile(np.array([1.0, 0.0], np.float32), (len(mask), 1))
    value = np.ones(len(mask), np.float32) if affordance is None else np.asarray(affordance, np.float32)
    if value.shape != mask.shape:
        raise ValueError(f"affordance: expected one value per cloud point {mask.shape}, got {value.shape}")
    features = np.stack([value, one_hot[:, 1], one_hot[:, 0]], axis=1)
    return np.where(mask[:, None], features, 0.0).astype(np.float32)


def student_inputs(observation: dict, affordance: np.ndarray | None = None, modality_flags: bool = True) -> dict:
    """One observation's network inputs: ``points`` (N, 3), ``features`` (N, 3), ``mask`` (N,)
    bool, ``proprio`` (PROPRIO_DIM,)."""
    return {"points": normalised_points(observation),
            "features": point_features(observation, affordance, modality_flags),
            "mask": np.asarray(observation["cloud_mask"], dtype=bool), "proprio": proprioception(observation)}

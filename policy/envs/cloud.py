"""The external depth camera's point cloud by ray casting, and the visuo-tactile cloud of TARS.

No GL context is needed: ``mujoco.mj_multiRay`` casts one ray per pixel from the camera
centre. Hits are turned into world-frame points, cropped to the workspace box (the table top
inside it included) and sampled to a fixed count without replacement. The default camera
(136 x 102 rays, 45 degrees) sees 8,400-9,400 points inside the box, more than the 8,064
camera rows.

The visuo-tactile cloud has ``num_points`` rows: the first ``num_points - num_tactile`` are
camera points, the rest are ``num_tactile / 2`` slots per pad for its contact points (world
frame). Features are a one-hot ``[visual, tactile]``. A pad with fewer contact points than
slots (none when it is not in contact) leaves its remaining slots *empty*: point ``(0, 0, 0)``,
features ``(0, 0)`` and ``mask`` False, so they are never mixed with real contacts. When the
camera sees fewer points than its share, points are drawn with replacement.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from tactile import TactileReading


@dataclass(frozen=True)
class CloudConfig:
    """Camera and cloud parameters.

    Attributes:
        num_points: total rows of the cloud (camera + tactile slots).
        num_tactile: tactile slots, half per pad.
        width, height: rays (pixels) of the depth camera.
        fovy: rad, vertical field of view.
        position: (3,) m, camera centre in the world.
        lookat: (3,) m, point on the optical axis.
        crop_low, crop_high: (3,) m, workspace box the cloud is cropped to.
        max_range: m, rays ignore geoms further than this.
    """

    num_points: int = 8192
    num_tactile: int = 128
    width: int = 136
    height: int = 102
    fovy: float = np.deg2rad(45.0)
    position: tuple = (0.25, -0.75, 0.65)
    lookat: tuple = (0.55, 0.0, 0.08)
    crop_low: tuple = (0.15, -0.5, -0.005)
    crop_high: tuple = (1.0, 0.55, 0.6)
    max_range: float = 3.0

    def __post_init__(self):
        for name in ("num_points", "num_tactile", "width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                raise ValueError(f"{name}: expected a non-negative integer, got {value!r}")
        if self.num_tactile % 2 or not 0 <= self.num_tactile < self.num_points:
            raise ValueError(f"num_tactile: expected an even count below num_points={self.num_points}, "
                             f"got {self.num_tactile}")

    @classmethod
    def downsampled(cls, **overrides) -> "CloudConfig":
        """The 4x downsampled configuration: 2048 points, 32 of them tactile, 68 x 51 rays."""
        return cls(**{"num_points": 2048, "num_tactile": 32, "width": 68, "height": 51, **overrides})


def camera_rays(position, lookat, fovy: float, width: int, height: int) -> np.ndarray:
    """(height * width, 3) float64: unit world-frame ray directions through the pixel centres of
    a pinhole camera at ``position`` (3,) m looking at ``lookat`` (3,) m with vertical field of
    view ``fovy`` rad, row-major from the top-left pixel (image up is world +z)."""
    forward = np.asarray(lookat, dtype=np.float64) - np.asarray(position, dtype=np.float64)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    half_h = np.tan(fovy / 2)
    half_w = half_h * width / height
    u = (np.arange(width) + 0.5) / width * 2 - 1
    v = 1 - (np.arange(height) + 0.5) / height * 2
    uu, vv = np.meshgrid(u * half_w, v * half_h)
    rays = forward + uu[..., None] * right + vv[..., None] * up
    return (rays / np.linalg.norm(rays, axis=-1, keepdims=True)).reshape(-1, 3)


class DepthCamera:
    """Casts the camera's rays in one model; ``cast`` returns hit points and the geoms hit."""

    def __init__(self, model: mujoco.MjModel, config: CloudConfig):
        self.model = model
        self.config = config
        self.origin = np.asarray(config.position, dtype=np.float64)
        self.rays = camera_rays(config.position, config.lookat, config.fovy, config.width, config.height)
        self._flat = self.rays.ravel().copy()
        self._geoms = np.empty(len(self.rays), dtype=np.int32)
        self._dist = np.empty(len(self.rays))
        self._normals = np.empty(self.rays.size)

    def cast(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per ray: distance (R,) m (-1 for a miss), geom id (R,) int (-1 for a miss) and the
        surface normal (R, 3) at the hit."""
        mujoco.mj_multiRay(self.model, data, self.origin, self._flat, None, 1, -1, self._geoms, self._dist,
                           self._normals, len(self._dist), self.config.max_range)
        return self._dist.copy(), self._geoms.copy(), self._normals.reshape(-1, 3).copy()

    def points(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """World-frame hit points inside the crop box, (P, 3) m, and their geom ids (P,)."""
        dist, geoms, _ = self.cast(data)
        hit = dist >= 0
        points = self.origin + self.rays[hit] * dist[hit, None]
        inside = np.all((points >= self.config.crop_low) & (points <= self.config.crop_high), axis=1)
        return points[inside], geoms[hit][inside]


def visuo_tactile_cloud(visual: np.ndarray, readings: tuple[TactileReading, ...], config: CloudConfig,
                        rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The fixed-size TARS cloud.

    Args:
        visual: (P, 3) m, cropped camera points (world frame).
        readings: one ``TactileReading`` per pad (points in the sensor frame).
        config: sizes.
        rng: draws the camera points (and a pad's points when it has more than its slots).

    Returns:
        points (N, 3) float64 m world frame, features (N, 2) float32 one-hot [visual, tactile],
        mask (N,) bool (False on empty tactile slots), and the indices (N_visual,) int of the
        chosen camera points in ``visual`` (-1 when the camera saw nothing).
    """
    n_visual = config.num_points - config.num_tactile
    points = np.zeros((config.num_points, 3))
    features = np.zeros((config.num_points, 2), dtype=np.float32)
    mask = np.zeros(config.num_points, dtype=bool)
    if len(visual):
        chosen = rng.choice(len(visual), size=n_visual, replace=len(visual) < n_visual)
        points[:n_visual] = visual[chosen]
        features[:n_visual, 0] = 1.0
        mask[:n_visual] = True
    else:
        chosen = np.full(n_visual, -1)
    per_pad = config.num_tactile // len(readings)
    for k, reading in enumerate(readings):
        world = reading.points_world()
        if len(world) > per_pad:
            world = world[np.sort(rng.choice(len(world), size=per_pad, replace=False))]
        start = n_visual + k * per_pad
        points[start:start + len(world)] = world
        features[start:start + len(world), 1] = 1.0
        mask[start:start + len(world)] = True
    return points, features, mask, chosen

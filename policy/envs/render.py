"""Pictures of the scene without OpenGL: one ``mj_multiRay`` ray per pixel, Lambert shading.

Each pixel takes the colour of the geom its ray hits, shaded by a headlight and a light from
above (``AMBIENT + HEADLIGHT * |n . -ray| + TOPLIGHT * max(n . z, 0)``); misses show the
background. Used by ``Env.render()`` and the ``tars render`` command.
"""

from __future__ import annotations

import mujoco
import numpy as np

from policy.envs.cloud import camera_rays

VIEW_POSITION = (1.25, -0.75, 0.75)  # m, a view from the front right of the workspace
VIEW_LOOKAT = (0.5, 0.0, 0.1)
VIEW_FOVY = np.deg2rad(45.0)
AMBIENT, HEADLIGHT, TOPLIGHT = 0.3, 0.5, 0.25
BACKGROUND = (0.85, 0.88, 0.92)


def render_scene(model: mujoco.MjModel, data: mujoco.MjData, width: int = 240, height: int = 180,
                 position=VIEW_POSITION, lookat=VIEW_LOOKAT, fovy: float = VIEW_FOVY) -> np.ndarray:
    """(height, width, 3) uint8 RGB picture of the current state (call after ``mj_forward``)."""
    rays = camera_rays(position, lookat, fovy, width, height)
    geoms = np.empty(len(rays), dtype=np.int32)
    dist = np.empty(len(rays))
    normals = np.empty(rays.size)
    mujoco.mj_multiRay(model, data, np.asarray(position, dtype=np.float64), rays.ravel().copy(), None, 1, -1,
                       geoms, dist, normals, len(rays), 10.0)
    normals = normals.reshape(-1, 3)
    hit = geoms >= 0
    shade = (AMBIENT + HEADLIGHT * np.abs(np.sum(normals * rays, axis=1))
             + TOPLIGHT * np.clip(normals[:, 2], 0.0, None))
    image = np.tile(np.asarray(BACKGROUND), (len(rays), 1))
    image[hit] = model.geom_rgba[geoms[hit], :3] * shade[hit, None]
    return (np.clip(image, 0.0, 1.0) * 255).astype(np.uint8).reshape(height, width, 3)


def frame_strip(frames: list[np.ndarray], labels: list[str]) -> np.ndarray:
    """Frames (each (H, W, 3) uint8 RGB) side by side, each with its label, 2-pixel gaps."""
    import cv2

    tiles = []
    for frame, label in zip(frames, labels):
        tile = np.ascontiguousarray(frame.copy())
        cv2.putText(tile, label, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        tiles.append(np.pad(tile, ((0, 0), (0, 2), (0, 0)), constant_values=255))
    return np.concatenate(tiles, axis=1)

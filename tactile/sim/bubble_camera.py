"""The bubble's internal RGB-D camera, rendered without OpenGL: a numpy ray-cast rasteriser.

MuJoCo rays do not hit flexes and a textured flex needs an OpenGL context, so the membrane
mesh is rasterised here. Every pixel's ray ``(ray_x, ray_y, 1)`` (camera frame) is intersected
exactly with the triangles whose projected bounding box covers the pixel; the nearest hit
gives the depth (camera-frame z, m) and barycentric coordinates, which interpolate the
texture coordinates of a printed pattern fixed to the membrane material.

Frames: ``p_cam = R @ p_mesh`` with ``R`` a rotation of 25 degrees about y, the camera at the
mesh-frame origin, like the real sensor (see the punyo-press dataset README).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

REAL_SENSOR_TILT = np.deg2rad(25.0)  # rad, about y, from the punyo-press README
# Pinhole fit of the real D405 at 640 x 480 (punyo-press camera.npz), scaled with resolution.
REAL_PINHOLE_640 = (435.0, 434.0, 313.7, 247.5)  # fx, fy, cx, cy in px


def camera_from_mesh_rotation(tilt: float = REAL_SENSOR_TILT) -> np.ndarray:
    """(3, 3) ``R`` with ``p_cam = R @ p_mesh``: a rotation by ``tilt`` rad about y."""
    c, s = np.cos(tilt), np.sin(tilt)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


@dataclass(frozen=True)
class BubbleCamera:
    """A pinhole camera inside the bubble at the mesh origin.

    Attributes:
        width, height: px.
        fx, fy, cx, cy: px, pinhole intrinsics; pixel (row i, column j) has centre (j, i).
        rotation: (3, 3) ``camera_from_mesh`` rotation (no translation).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    rotation: np.ndarray

    def __post_init__(self):
        for name in ("width", "height"):
            value = getattr(self, name)
            if int(value) != value or not 8 <= value <= 4096:
                raise ValueError(f"{name}: expected an integer pixel count in [8, 4096], got {value!r}")
        for name in ("fx", "fy"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"{name}: expected a focal length > 0 px, got {getattr(self, name)!r}")
        rotation = np.asarray(self.rotation, dtype=float)
        if rotation.shape != (3, 3) or not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-9):
            raise ValueError(f"rotation: expected a (3, 3) rotation matrix, got {self.rotation!r}")
        rotation = rotation.copy()
        rotation.flags.writeable = False
        object.__setattr__(self, "rotation", rotation)

    @classmethod
    def like_real_sensor(cls, width: int = 320, height: int = 240) -> "BubbleCamera":
        """The real sensor's pinhole and mounting, intrinsics scaled to ``width`` x ``height``."""
        fx, fy, cx, cy = REAL_PINHOLE_640
        sx, sy = width / 640.0, height / 480.0
        # Scale about pixel-centre coordinates: centre of pixel 0 is 0, so c' = (c + 0.5) s - 0.5.
        return cls(width=width, height=height, fx=fx * sx, fy=fy * sy, cx=(cx + 0.5) * sx - 0.5,
                   cy=(cy + 0.5) * sy - 0.5, rotation=camera_from_mesh_rotation())

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(ray_x, ray_y)``, each (H, W) float32: pixel point in the camera frame is ``(ray_x z, ray_y z, z)``."""
        j, i = np.meshgrid(np.arange(self.width), np.arange(self.height))
        return ((j - self.cx) / self.fx).astype(np.float32), ((i - self.cy) / self.fy).astype(np.float32)

    def render(self, vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ray-cast the mesh.

        Args:
            vertices: (M, 3) float64, m, mesh frame.
            triangles: (T, 3) int.

        Returns:
            depth: (H, W) float64, m, camera-frame z of the nearest hit, 0 where none.
            triangle: (H, W) int64, hit triangle index, -1 where none.
            barycentric: (H, W, 3) float64, weights of the hit point on its triangle.
        """
        vertices = np.asarray(vertices, dtype=float)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.all(np.isfinite(vertices)):
            raise ValueError(f"vertices: expected finite (M, 3) positions in m, got shape {vertices.shape}")
        p = vertices @ self.rotation.T  # (M, 3) camera frame
        tri = np.asarray(triangles, dtype=np.int64)
        corners = p[tri]  # (T, 3, 3)
        in_front = np.all(corners[:, :, 2] > 1e-4, axis=1)
        tri_ids = np.flatnonzero(in_front)
        corners = corners[tri_ids]
        u = self.fx * corners[:, :, 0] / corners[:, :, 2] + self.cx  # (T', 3) px
        v = self.fy * corners[:, :, 1] / corners[:, :, 2] + self.cy
        j0 = np.clip(np.ceil(u.min(1)), 0, self.width).astype(np.int64)
        j1 = np.clip(np.floor(u.max(1)) + 1, 0, self.width).astype(np.int64)
        i0 = np.clip(np.ceil(v.min(1)), 0, self.height).astype(np.int64)
        i1 = np.clip(np.floor(v.max(1)) + 1, 0, self.height).astype(np.int64)
        w, h = np.maximum(j1 - j0, 0), np.maximum(i1 - i0, 0)
        counts = w * h
        owner = np.repeat(np.arange(len(tri_ids)), counts)  # candidate pixel -> triangle
        local = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        rows = i0[owner] + local // np.maximum(w[owner], 1)
        cols = j0[owner] + local % np.maximum(w[owner], 1)
        direction = np.column_stack([(cols - self.cx) / self.fx, (rows - self.cy) / self.fy,
                                     np.ones(len(rows))])  # (P, 3)
        # Moller-Trumbore on every candidate (ray origin = camera centre).
        a = corners[owner, 0]
        e1, e2 = corners[owner, 1] - a, corners[owner, 2] - a
        pvec = np.cross(direction, e2)
        det = np.einsum("ij,ij->i", e1, pvec)
        ok = np.abs(det) > 1e-15
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tvec = -a
        b1 = np.einsum("ij,ij->i", tvec, pvec) * inv
        qvec = np.cross(tvec, e1)
        b2 = np.einsum("ij,ij->i", direction, qvec) * inv
        z = np.einsum("ij,ij->i", e2, qvec) * inv  # ray parameter = camera z since d_z = 1
        eps = 1e-9
        hit = ok & (b1 >= -eps) & (b2 >= -eps) & (b1 + b2 <= 1.0 + eps) & (z > 0.0)
        pixel = rows[hit] * self.width + cols[hit]
        order = np.lexsort((z[hit], pixel))
        first = order[np.r_[True, pixel[order][1:] != pixel[order][:-1]]] if len(order) else order
        depth = np.zeros(self.height * self.width)
        triangle = np.full(self.height * self.width, -1, dtype=np.int64)
        barycentric = np.zeros((self.height * self.width, 3))
        chosen = np.flatnonzero(hit)[first]
        depth[pixel[first]] = z[chosen]
        triangle[pixel[first]] = tri_ids[owner[chosen]]
        barycentric[pixel[first]] = np.column_stack([1.0 - b1[chosen] - b2[chosen], b1[chosen], b2[chosen]])
        shape = (self.height, self.width)
        return depth.reshape(shape), triangle.reshape(shape), barycentric.reshape(shape + (3,))


def pattern_texture(rng: np.random.Generator, size: int = 512, dots: int = 900) -> np.ndarray:
    """(size, size, 3) uint8 BGR texture: a pale latex with random dark dots of mixed colours.

    The dots give dense optical flow something to track; they are drawn from ``rng``.
    """
    import cv2

    if size < 16:
        raise ValueError(f"size: expected >= 16 px, got {size}")
    texture = np.full((size, size, 3), (170, 200, 225), dtype=np.uint8)  # BGR latex tone
    centres = rng.uniform(0, size, size=(dots, 2)).astype(int)
    radii = rng.integers(2, max(3, size // 90), size=dots, endpoint=True)
    colours = rng.integers(20, 140, size=(dots, 3))
    for (x, y), radius, colour in zip(centres, radii, colours):
        cv2.circle(texture, (int(x), int(y)), int(radius), tuple(int(c) for c in colour), -1, cv2.LINE_AA)
    return cv2.GaussianBlur(texture, (3, 3), 0)


def membrane_texcoords(rest_vertices: np.ndarray, rim: np.ndarray) -> np.ndarray:
    """(M, 2) float64 texture coordinates in [0, 1]: the stress-free x, y over the rim's box.

    Taken from the stress-free shape, so the pattern is attached to the membrane material.
    """
    xy = rest_vertices[:, :2]
    low, high = xy[rim].min(0), xy[rim].max(0)
    return (xy - low) / (high - low)


def render_rgbd(camera: BubbleCamera, vertices: np.ndarray, triangles: np.ndarray,
                texcoords: np.ndarray, texture: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The camera's image pair of the membrane.

    Args:
        vertices: (M, 3) m, mesh frame. triangles: (T, 3). texcoords: (M, 2) in [0, 1].
        texture: (S, S, 3) uint8 BGR, from `pattern_texture`.

    Returns:
        colour: (H, W, 3) uint8 BGR, the pattern shaded by the cosine between the view ray
            and the surface normal (a light at the camera); black where no membrane.
        depth: (H, W) float64, m, camera-frame z; 0 where no membrane.
    """
    import cv2

    depth, triangle, weights = camera.render(vertices, triangles)
    hit = triangle >= 0
    tri = np.asarray(triangles)[triangle[hit]]  # (P, 3)
    uv = np.einsum("pk,pkc->pc", weights[hit], texcoords[tri])  # (P, 2)
    size = texture.shape[0]
    map_x = np.full(depth.shape, -1.0, dtype=np.float32)
    map_y = np.full(depth.shape, -1.0, dtype=np.float32)
    map_x[hit] = uv[:, 0] * (size - 1)
    map_y[hit] = uv[:, 1] * (size - 1)
    colour = cv2.remap(texture, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    p = vertices @ camera.rotation.T
    corners = p[tri]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    ray_x, ray_y = camera.rays()
    view = np.column_stack([ray_x[hit], ray_y[hit], np.ones(hit.sum())])
    cosine = np.abs(np.einsum("ij,ij->i", normal, view)) / (
        np.linalg.norm(normal, axis=1) * np.linalg.norm(view, axis=1))
    shade = np.zeros(depth.shape)
    shade[hit] = 0.55 + 0.45 * cosine
    colour = np.clip(colour * shade[..., None], 0, 255).astype(np.uint8)
    colour[~hit] = 0
    return colour, depth

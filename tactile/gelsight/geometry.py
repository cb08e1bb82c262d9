"""The GelSight Mini's sensing geometry: image size, pixel scale, gel thickness, pixel <-> metre maps.

Sensor frame: origin at the centre of the undeformed gel surface, ``+z`` out of the gel towards
the object, ``+x`` along the image columns, ``+y`` along the image rows. An indentation of depth
``h`` puts the gel surface at ``z = -h``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Published GelSight Mini figures: 320 x 240 image at about 0.0634 mm per pixel (a 20.3 x 15.2 mm
# sensing area); the gel is a few mm thick.
IMAGE_WIDTH = 320
IMAGE_HEIGHT = 240
METRES_PER_PIXEL = 0.0634e-3
GEL_THICKNESS = 0.004


@dataclass(frozen=True)
class PadGeometry:
    """Where the pad's pixels are, in metres.

    Attributes:
        width_px, height_px: image size in pixels (columns, rows).
        metres_per_pixel: m per pixel on the gel surface.
        gel_thickness: m, thickness of the elastomer layer.
        ray_stride: pixels per height-map sample of the pad simulation (the height map is
            ``(height_px // ray_stride, width_px // ray_stride)``).
    """

    width_px: int = IMAGE_WIDTH
    height_px: int = IMAGE_HEIGHT
    metres_per_pixel: float = METRES_PER_PIXEL
    gel_thickness: float = GEL_THICKNESS
    ray_stride: int = 4

    def __post_init__(self):
        for name in ("width_px", "height_px", "ray_stride"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name}: expected a positive integer number of pixels, got {value!r}")
        if self.width_px % self.ray_stride or self.height_px % self.ray_stride:
            raise ValueError(f"ray_stride: expected a divisor of the image size {self.width_px}x{self.height_px}, "
                             f"got {self.ray_stride}")
        for name in ("metres_per_pixel", "gel_thickness"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"{name}: expected a positive length in m, got {value!r}")

    @property
    def image_shape(self) -> tuple[int, int]:
        """(rows, columns) of the tactile image."""
        return self.height_px, self.width_px

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(rows, columns) of the simulated height map."""
        return self.height_px // self.ray_stride, self.width_px // self.ray_stride

    @property
    def size(self) -> tuple[float, float]:
        """(width, height) of the sensing area, m."""
        return self.width_px * self.metres_per_pixel, self.height_px * self.metres_per_pixel

    def pixel_to_sensor(self, columns, rows) -> np.ndarray:
        """Pixel coordinates (any shape, pixel centres at integers) -> (..., 2) x, y in m."""
        columns = np.asarray(columns, dtype=np.float64)
        rows = np.asarray(rows, dtype=np.float64)
        x = (columns + 0.5 - self.width_px / 2) * self.metres_per_pixel
        y = (rows + 0.5 - self.height_px / 2) * self.metres_per_pixel
        return np.stack([x, y], axis=-1)

    def grid_xy(self) -> np.ndarray:
        """(rows, columns, 2) float64, m: x, y of the centre of every height-map cell."""
        rows, columns = self.grid_shape
        centre = (self.ray_stride - 1) / 2
        c = np.arange(columns) * self.ray_stride + centre
        r = np.arange(rows) * self.ray_stride + centre
        return self.pixel_to_sensor(*np.meshgrid(c, r))

    def contains(self, points) -> np.ndarray:
        """(N,) bool: which (N, 3) m points lie over the sensing area and within the gel depth."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        half_w, half_h = self.size[0] / 2, self.size[1] / 2
        return ((np.abs(points[:, 0]) <= half_w) & (np.abs(points[:, 1]) <= half_h)
                & (points[:, 2] <= 1e-9) & (points[:, 2] >= -self.gel_thickness))


def pick_mask_cells(mask: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """(min(count, mask.sum()),) int: flat indices of up to ``count`` distinct cells of a boolean
    ``mask``, drawn by ``rng`` without replacement, in row-major order."""
    cells = np.flatnonzero(mask)
    if cells.size > count:
        cells = np.sort(rng.choice(cells, size=count, replace=False))
    return cells


def sample_mask_points(mask: np.ndarray, xy: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """Draw up to ``count`` distinct cells of a boolean ``mask`` without replacement.

    Args:
        mask: (R, C) bool.
        xy: (R, C, k) values to return for each cell (for example x, y, z in m).
        count: number of points wanted; fewer come back when the mask has fewer cells.
        rng: the generator that picks the cells (`pick_mask_cells`).

    Returns:
        (min(count, mask.sum()), k) float64, in row-major cell order.
    """
    return xy.reshape(-1, xy.shape[-1])[pick_mask_cells(mask, count, rng)].astype(np.float64)

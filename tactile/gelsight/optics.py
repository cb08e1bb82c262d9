"""Optical model of a GelSight Mini: height map and load -> the (240, 320, 3) uint8 RGB image.

Pipeline: upsample the simulated height map to image resolution, smooth it as the elastomer
spreads a deformation (the surface follows a rigid indenter inside the contact and falls off
outside it), surface normals from its gradient, three coloured lights 120 degrees apart with
Lambert diffuse and Blinn-Phong specular terms, a vignetted background, dark markers moved
by the contact (``tactile.gelsight.markers``), and Gaussian sensor noise.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from functools import lru_cache

import cv2
import numpy as np

from tactile.gelsight.geometry import PadGeometry
from tactile.gelsight.markers import blur, displacement_field, marker_pattern


@dataclass(frozen=True)
class OpticalConfig:
    """Parameters of the optical model (defaults resemble a GelSight Mini image).

    Attributes:
        spread: m, standard deviation of the elastomer's smoothing of a deformation.
        light_elevation: rad, elevation of the three lights above the gel plane.
        light_azimuth: rad, azimuth of the red light; green and blue follow at +120, +240 deg.
        light_gain: (3,) diffuse gain of the red, green and blue lights.
        ambient: fraction of the background colour seen without any light term.
        specular: gain of the specular highlights; shininess: their Blinn-Phong exponent.
        background: (3,) RGB in [0, 1] of the flat gel.
        vignetting: relative darkening at the image corners.
        noise: standard deviation of the sensor noise, 8-bit grey levels.
        marker_pitch, marker_radius: m; marker_darkness: fraction of light a marker absorbs;
        marker_offset: (2,) m shift of the marker grid.
        shear_modulus: Pa, of the gel (sets marker motion under shear and twist).
        shear_spread: m, distance over which the gel spreads a tangential load (about half
            its thickness).
        dilation: dimensionless gain of the outward marker motion under indentation.
    """

    spread: float = 0.35e-3
    light_elevation: float = np.deg2rad(35.0)
    light_azimuth: float = np.deg2rad(90.0)
    light_gain: tuple = (0.6, 0.6, 0.6)
    ambient: float = 0.45
    specular: float = 0.12
    shininess: float = 20.0
    background: tuple = (0.47, 0.55, 0.5)
    vignetting: float = 0.3
    noise: float = 1.5
    marker_pitch: float = 1.6e-3
    marker_radius: float = 0.22e-3
    marker_darkness: float = 0.7
    marker_offset: tuple = (0.0, 0.0)
    shear_modulus: float = 1e6
    shear_spread: float = 1.5e-3
    dilation: float = 0.3

    def __post_init__(self):
        for f in fields(self):
            value = np.asarray(getattr(self, f.name), dtype=np.float64)
            if not np.all(np.isfinite(value)):
                raise ValueError(f"{f.name}: expected finite values, got {getattr(self, f.name)!r}")
        for name in ("spread", "shininess", "marker_pitch", "marker_radius", "shear_modulus", "shear_spread"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name}: expected a positive value, got {getattr(self, name)!r}")
        if self.noise < 0:
            raise ValueError(f"noise: expected >= 0 grey levels, got {self.noise!r}")

    def light_directions(self) -> np.ndarray:
        """(3, 3) float32: unit direction towards the red, green and blue lights, sensor frame."""
        azimuths = self.light_azimuth + np.deg2rad([0.0, 120.0, 240.0])
        c = np.cos(self.light_elevation)
        return np.stack([c * np.cos(azimuths), c * np.sin(azimuths),
                         np.full(3, np.sin(self.light_elevation))], axis=1).astype(np.float32)


@dataclass(frozen=True)
class Randomization:
    """Domain randomisation ranges: each draw scales a parameter by ``1 + U(-r, r)``
    (offsets are drawn in m, angles in rad)."""

    light_gain: float = 0.15
    background: float = 0.1
    ambient: float = 0.1
    spread: float = 0.25
    vignetting: float = 0.5
    noise: float = 0.5
    light_azimuth: float = np.deg2rad(8.0)
    light_elevation: float = np.deg2rad(5.0)
    marker_offset: float = 0.8e-3
    shear_modulus: float = 0.15

    def sample(self, base: OpticalConfig, rng: np.random.Generator) -> OpticalConfig:
        """A copy of ``base`` with every randomised parameter drawn from its range."""
        def scale(value, r, size=None):
            return value * (1.0 + rng.uniform(-r, r, size))
        return replace(
            base,
            light_gain=tuple(scale(np.asarray(base.light_gain), self.light_gain, 3)),
            background=tuple(np.clip(scale(np.asarray(base.background), self.background, 3), 0, 1)),
            ambient=scale(base.ambient, self.ambient),
            spread=scale(base.spread, self.spread),
            vignetting=scale(base.vignetting, self.vignetting),
            noise=scale(base.noise, self.noise),
            light_azimuth=base.light_azimuth + rng.uniform(-self.light_azimuth, self.light_azimuth),
            light_elevation=base.light_elevation + rng.uniform(-self.light_elevation, self.light_elevation),
            marker_offset=tuple(rng.uniform(-self.marker_offset, self.marker_offset, 2)),
            shear_modulus=scale(base.shear_modulus, self.shear_modulus),
        )


def smooth_indentation(height_map: np.ndarray, geometry: PadGeometry, spread: float) -> np.ndarray:
    """(H, W) float32, m: the height map at image resolution, spread by the elastomer.

    Inside the contact the gel follows the indenter (the maximum keeps the true depth), outside it
    the Gaussian-smoothed indentation makes the surface fall off gradually.
    """
    full = cv2.resize(height_map.astype(np.float32), (geometry.width_px, geometry.height_px),
                      interpolation=cv2.INTER_LINEAR)
    return np.maximum(full, blur(full, spread / geometry.metres_per_pixel))


@lru_cache(maxsize=8)
def _pixel_grid(geometry: PadGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Column and row index maps (H, W) float32, and the squared normalised radius (H, W)."""
    columns, rows = np.meshgrid(np.arange(geometry.width_px, dtype=np.float32),
                                np.arange(geometry.height_px, dtype=np.float32))
    r2 = ((columns - (geometry.width_px - 1) / 2) / (geometry.width_px / 2)) ** 2 \
        + ((rows - (geometry.height_px - 1) / 2) / (geometry.height_px / 2)) ** 2
    for array in (columns, rows, r2):
        array.flags.writeable = False
    return columns, rows, r2


def render(height_map, load, geometry: PadGeometry, config: OpticalConfig,
           rng: np.random.Generator) -> np.ndarray:
    """Render the tactile image.

    Args:
        height_map: (R, C) m, indentation (>= 0) on ``geometry.grid_shape`` (or on the image
            grid (H, W)).
        load: (6,) N, N*m, wrench on the pad in the sensor frame (drives the markers).
        geometry: pad geometry.
        config: optical parameters.
        rng: draws the sensor noise.

    Returns:
        (H, W, 3) uint8 RGB image.
    """
    height_map = np.asarray(height_map, dtype=np.float32)
    if height_map.shape not in (geometry.grid_shape, geometry.image_shape):
        raise ValueError(f"height_map: expected shape {geometry.grid_shape} or {geometry.image_shape} in m, "
                         f"got {height_map.shape}")
    if not np.all(np.isfinite(height_map)) or np.any(height_map < 0):
        raise ValueError("height_map: expected finite, non-negative indentations in m")
    load = np.asarray(load, dtype=np.float64)
    if load.shape != (6,) or not np.all(np.isfinite(load)):
        raise ValueError(f"load: expected a finite (6,) wrench in N and N*m, got shape {load.shape}")
    m = geometry.metres_per_pixel
    columns, rows, r2 = _pixel_grid(geometry)
    surface = smooth_indentation(height_map, geometry, config.spread)
    gx = cv2.Sobel(surface, cv2.CV_32F, 1, 0, ksize=3) / np.float32(8 * m)
    gy = cv2.Sobel(surface, cv2.CV_32F, 0, 1, ksize=3) / np.float32(8 * m)
    inverse_norm = 1.0 / np.sqrt(gx * gx + gy * gy + 1.0)
    normals = np.stack([gx * inverse_norm, gy * inverse_norm, inverse_norm], axis=-1)  # (H, W, 3)
    lights = config.light_directions()
    diffuse = np.maximum(normals @ lights.T, 0.0)  # (H, W, 3): one light per colour channel
    halfway = lights + np.float32([0, 0, 1])
    halfway /= np.linalg.norm(halfway, axis=1, keepdims=True)
    highlight = np.maximum(normals @ halfway.T, 0.0) ** np.float32(config.shininess)
    shade = np.float32(config.ambient) + diffuse * np.asarray(config.light_gain, dtype=np.float32)
    vignette = 1.0 - np.float32(config.vignetting / 2) * r2  # (H, W); 1 - vignetting at the corners
    base = np.asarray(config.background, dtype=np.float32) * vignette[..., None]
    image = base * shade + np.float32(config.specular) * highlight

    shift = displacement_field(surface, load, geometry, config.shear_spread, config.shear_modulus,
                               config.dilation)
    pattern = marker_pattern(geometry, config.marker_pitch, config.marker_radius, tuple(config.marker_offset))
    moved = cv2.remap(pattern, columns - shift[..., 0] / np.float32(m), rows - shift[..., 1] / np.float32(m),
                      interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    image *= (1.0 - np.float32(config.marker_darkness) * moved)[..., None]
    image *= np.float32(255.0)
    if config.noise > 0:
        image += rng.standard_normal(image.shape, dtype=np.float32) * np.float32(config.noise)
    return np.clip(image + 0.5, 0, 255).astype(np.uint8)


def render_reference(geometry: PadGeometry, config: OpticalConfig, rng: np.random.Generator) -> np.ndarray:
    """(H, W, 3) uint8: the image of the untouched gel (zero height map, no load)."""
    return render(np.zeros(geometry.grid_shape), np.zeros(6), geometry, config, rng)

"""Marker motion on the gel: dilation with indentation, translation with shear, rotation with twist.

The gel is treated as an elastic layer: the surface traction follows the contact pressure
(taken proportional to the indentation, a Winkler foundation), shear and twist loads are
spread over it in proportion, and the surface moves by ``thickness / shear_modulus`` times the
traction smoothed over ``shear_spread`` (about half the gel thickness, the distance over which
a layer spreads a point load). Indentation also pushes the surface outward, down the slope of
the smoothed indentation. Fields are computed on a 4x coarser grid and upsampled.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from tactile.gelsight.geometry import PadGeometry

COARSE = 4  # pixels per cell of the grid the displacement field is computed on


def blur(field: np.ndarray, sigma_px: float) -> np.ndarray:
    """Gaussian blur of a (H, W) or (H, W, k) float32 field with standard deviation in pixels."""
    return cv2.GaussianBlur(field, (0, 0), sigmaX=max(sigma_px, 1e-3), borderType=cv2.BORDER_REPLICATE)


@lru_cache(maxsize=8)
def _coarse_xy(geometry: PadGeometry) -> np.ndarray:
    rows, columns = geometry.height_px // COARSE, geometry.width_px // COARSE
    centre = (COARSE - 1) / 2
    xy = geometry.pixel_to_sensor(*np.meshgrid(np.arange(columns) * COARSE + centre,
                                               np.arange(rows) * COARSE + centre))
    xy.flags.writeable = False
    return xy


def displacement_field(indentation: np.ndarray, load: np.ndarray, geometry: PadGeometry,
                       shear_spread: float, shear_modulus: float, dilation: float) -> np.ndarray:
    """In-plane displacement of the gel surface.

    Args:
        indentation: (H, W) float32, m, smoothed indentation at image resolution.
        load: (6,) N, N*m, wrench on the pad in the sensor frame; uses Fx, Fy and Tz.
        geometry: pixel scale and gel thickness.
        shear_spread: m, smoothing length of the tangential displacement.
        shear_modulus: Pa, of the gel.
        dilation: dimensionless gain of the outward push from indentation.

    Returns:
        (H, W, 2) float32, m, displacement (x, y) of the surface material at each pixel.
    """
    cell = geometry.metres_per_pixel * COARSE
    xy = _coarse_xy(geometry)  # (h, w, 2) m
    pressure = cv2.resize(indentation, (xy.shape[1], xy.shape[0]), interpolation=cv2.INTER_AREA)
    total = float(pressure.sum())
    sigma = shear_spread / cell
    traction = np.zeros(pressure.shape + (2,), dtype=np.float64)  # Pa
    if total > 0:
        weights = pressure / total  # (h, w), sums to 1
        centre = np.tensordot(weights, xy, axes=2)  # (2,) pressure centroid, m
        r = xy - centre  # (h, w, 2)
        shear = np.asarray(load[:2], dtype=np.float64)
        twist = float(load[5]) - (centre[0] * shear[1] - centre[1] * shear[0])  # about the centroid
        polar = float(np.sum(weights * np.sum(r * r, axis=-1)))  # m^2
        traction += weights[..., None] * shear / cell ** 2
        if polar > 0:
            perpendicular = np.stack([-r[..., 1], r[..., 0]], axis=-1)  # z x r
            traction += weights[..., None] * perpendicular * (twist / (polar * cell ** 2))
    shift = blur(traction.astype(np.float32), sigma) * np.float32(geometry.gel_thickness / shear_modulus)
    spread = blur(pressure, sigma)
    slope_x = cv2.Sobel(spread, cv2.CV_32F, 1, 0, ksize=3) / np.float32(8 * cell)
    slope_y = cv2.Sobel(spread, cv2.CV_32F, 0, 1, ksize=3) / np.float32(8 * cell)
    outward = np.stack([slope_x, slope_y], axis=-1) * np.float32(-dilation * geometry.gel_thickness)
    return cv2.resize(shift + outward, (geometry.width_px, geometry.height_px), interpolation=cv2.INTER_LINEAR)


@lru_cache(maxsize=64)
def marker_pattern(geometry: PadGeometry, pitch: float, radius: float, offset=(0.0, 0.0)) -> np.ndarray:
    """(H, W) float32 in [0, 1], read-only: soft round markers on a square grid.

    Args:
        geometry: image size and pixel scale.
        pitch: m, marker spacing.
        radius: m, marker radius.
        offset: (2,) m, shift of the whole grid from the pad centre (domain randomisation).
    """
    xy = geometry.pixel_to_sensor(*np.meshgrid(np.arange(geometry.width_px), np.arange(geometry.height_px)))
    local = (xy - np.asarray(offset)) / pitch
    distance = np.hypot(*np.moveaxis(local - np.round(local), -1, 0)) * pitch  # (H, W) m to nearest marker
    pattern = np.clip((radius - distance) / geometry.metres_per_pixel + 0.5, 0.0, 1.0).astype(np.float32)
    pattern.flags.writeable = False
    return pattern

"""The simple baseline the CNN is compared with: a linear model on the summed difference image.

Features of an (image, reference) pair: per colour channel, the sums of the signed and the
absolute difference and their first moments in x and y (m), 18 numbers; the wrench is an
affine function of them, fitted by ridge-regularised least squares.
"""

from __future__ import annotations

import numpy as np

from tactile.gelsight.geometry import PadGeometry

FEATURE_SCALE = 1e-5  # grey levels per pixel summed over the image -> order-one features


def features(images: np.ndarray, references: np.ndarray, geometry: PadGeometry) -> np.ndarray:
    """(B, H, W, 3) uint8 pairs -> (B, 18) float64 summed-difference features."""
    difference = images.astype(np.float32) - references.astype(np.float32)  # (B, H, W, 3)
    xy = geometry.pixel_to_sensor(*np.meshgrid(np.arange(geometry.width_px), np.arange(geometry.height_px)))
    x = (xy[..., 0] / geometry.size[0]).astype(np.float32)  # dimensionless, -0.5 .. 0.5
    y = (xy[..., 1] / geometry.size[1]).astype(np.float32)
    columns = []
    for field in (difference, np.abs(difference)):
        columns += [field.sum(axis=(1, 2)), np.einsum("bhwc,hw->bc", field, x), np.einsum("bhwc,hw->bc", field, y)]
    return np.concatenate(columns, axis=1).astype(np.float64) * FEATURE_SCALE


def fit(features_: np.ndarray, wrenches: np.ndarray, ridge: float = 1e-6) -> np.ndarray:
    """(k + 1, 6) coefficients of the affine model (last row: bias)."""
    design = np.hstack([features_, np.ones((len(features_), 1))])
    return np.linalg.solve(design.T @ design + ridge * np.eye(design.shape[1]), design.T @ wrenches)


def predict(features_: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
    """(B, 6) wrench, N and N*m."""
    return np.hstack([features_, np.ones((len(features_), 1))]) @ np.asarray(coefficients)

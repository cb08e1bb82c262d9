"""Contact region and contact points from a tactile image and its reference image (OpenCV).

Steps: remove the dark markers from both images by a grey-level closing (so marker motion
from shear and dilation is not taken for contact), take the per-pixel colour difference,
blur it, threshold it, clean it with morphological opening and closing, and fill the outer
contours of the regions large enough to be a contact, and shrink each region by the few
pixels the elastomer spreads the deformation past the contact edge. Works on any (240, 320, 3) uint8 RGB
pair, rendered or real.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from tactile.gelsight.geometry import PadGeometry, sample_mask_points
from tactile.gelsight.images import check_image


@dataclass(frozen=True)
class ContactConfig:
    """Parameters of the contact detector.

    Attributes:
        marker_kernel: pixels, side of the closing element that erases markers (> marker diameter).
        blur_sigma: pixels, Gaussian blur of the difference image.
        threshold: grey levels, summed over the three channels, above which a pixel differs.
        relative_threshold: within each region above ``threshold``, the fraction of the region's
            peak difference a pixel must reach (trims the halo the elastomer spreads around a
            contact, which widens with the indentation depth).
        morphology_kernel: pixels, side of the opening / closing element.
        erode: pixels the detected region is shrunk by at most (the elastomer's shading reaches
            a few pixels past the contact edge) ...
        erode_fraction: ... and at most this fraction of each region's inscribed radius, so
            small contacts shrink less instead of vanishing.
        min_area: pixels, smallest region kept.
    """

    marker_kernel: int = 11
    blur_sigma: float = 1.0
    threshold: float = 10.0
    relative_threshold: float = 0.3
    morphology_kernel: int = 5
    erode: float = 6.0
    erode_fraction: float = 0.3
    min_area: int = 20

    def __post_init__(self):
        for name in ("marker_kernel", "morphology_kernel", "min_area"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name}: expected a positive integer number of pixels, got {value!r}")
        for name in ("erode", "erode_fraction"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"{name}: expected a non-negative number, got {getattr(self, name)!r}")
        for name in ("blur_sigma", "threshold", "relative_threshold"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"{name}: expected a positive number, got {getattr(self, name)!r}")


def _square(size: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))


def difference(image: np.ndarray, reference: np.ndarray, config: ContactConfig) -> np.ndarray:
    """(H, W) float32, grey levels: blurred marker-free colour difference, summed over channels."""
    closing = _square(config.marker_kernel)
    clean = cv2.morphologyEx(image, cv2.MORPH_CLOSE, closing).astype(np.int16)
    clean_reference = cv2.morphologyEx(reference, cv2.MORPH_CLOSE, closing).astype(np.int16)
    summed = np.abs(clean - clean_reference).sum(axis=-1).astype(np.float32)
    return cv2.GaussianBlur(summed, (0, 0), config.blur_sigma)


def contact_mask(image, reference, geometry: PadGeometry | None = None,
                 config: ContactConfig | None = None) -> np.ndarray:
    """(H, W) bool: pixels where the gel is in contact.

    Args:
        image, reference: (H, W, 3) uint8 RGB, the current and the untouched gel.
        geometry: expected image size (default: the GelSight Mini).
        config: detector parameters.
    """
    geometry = geometry or PadGeometry()
    config = config or ContactConfig()
    image = check_image("image", image, geometry)
    reference = check_image("reference", reference, geometry)
    diff = difference(image, reference, config)
    count, labels = cv2.connectedComponents((diff > config.threshold).astype(np.uint8))
    peaks = np.zeros(count, dtype=np.float32)
    np.maximum.at(peaks, labels.ravel(), diff.ravel())
    peaks[0] = np.inf  # background
    binary = (diff > config.relative_threshold * peaks[labels]).astype(np.uint8)
    element = _square(config.morphology_kernel)
    binary = cv2.morphologyEx(binary, cv2.MORPH_OPEN, element)
    binary = cv2.morphologyEx(binary, cv2.MORPH_CLOSE, element)
    contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    filled = np.zeros_like(binary)
    kept = [c for c in contours if cv2.contourArea(c) >= config.min_area]
    cv2.drawContours(filled, kept, -1, 1, thickness=cv2.FILLED)
    inside = cv2.distanceTransform(filled, cv2.DIST_L2, 5)  # (H, W) px to the region's edge
    count, labels = cv2.connectedComponents(filled)
    radius = np.zeros(count, dtype=np.float32)
    np.maximum.at(radius, labels.ravel(), inside.ravel())
    shrink = np.minimum(np.float32(config.erode), np.float32(config.erode_fraction) * radius[labels])
    return (filled > 0) & (inside > shrink)


def mask_points(mask: np.ndarray, geometry: PadGeometry, count: int, rng: np.random.Generator) -> np.ndarray:
    """(min(count, mask.sum()), 3) float64, m: contact pixels on the gel surface plane (z = 0,
    as an image alone does not give the depth), sensor frame."""
    rows, columns = np.mgrid[0:geometry.height_px, 0:geometry.width_px]
    xy = geometry.pixel_to_sensor(columns, rows)
    xyz = np.concatenate([xy, np.zeros(xy.shape[:-1] + (1,))], axis=-1)
    return sample_mask_points(mask, xyz, count, rng)


def true_mask_image(mask: np.ndarray, geometry: PadGeometry) -> np.ndarray:
    """(H, W) bool: a simulator mask on the height-map grid, upsampled to image pixels."""
    return np.repeat(np.repeat(np.asarray(mask, dtype=bool), geometry.ray_stride, 0), geometry.ray_stride, 1)


def iou(predicted: np.ndarray, truth: np.ndarray) -> float:
    """Intersection over union of two boolean masks (1 when both are empty)."""
    union = np.logical_or(predicted, truth).sum()
    return float(np.logical_and(predicted, truth).sum() / union) if union else 1.0

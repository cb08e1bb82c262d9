"""Contact region and contact points from a tactile image and its reference image (OpenCV).

Steps: remove the dark markers from both images by a grey-level closing (so marker motion
from shear and dilation is not taken for contact), take the per-pixel colour difference,
blur it, threshold it, clean it with morphological opening and closing, and fill the outer
contours of the regions large enough to be a contact, and shrink each region by the few
pixels the elastomer spreads the deformation past the contact edge.

A flat-faced indenter (box, cylinder end, polyhedron face) leaves the gel flat inside the
contact, so the colour changes only along its rim, and the rim often reaches the image edge
or has gaps; the interior is then recovered from the gel's shape: photometric stereo on the
three coloured lights (per-channel ratio to the reference, one light direction per channel)
gives the surface gradient, a Poisson solve (DCT, Neumann border) integrates it to a relative
height, and (1) a region the rim leaves open is filled when it lies deeper than the rim
around it, (2) each contact is extended to the connected pixels deeper than half its peak
depth (the edge of a flat contact, where the elastomer's smoothing halves a step). Works on
any (240, 320, 3) uint8 RGB pair, rendered or real (with the lights' azimuth configured).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from tactile.gelsight.geometry import PadGeometry, pick_mask_cells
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
        light_azimuth: rad, azimuth in the image frame of the light that shades the red
            channel; green and blue follow at +120 and +240 degrees (the sensor's lighting).
        plateau_fraction: a contact is extended to the connected pixels whose recovered
            height exceeds this fraction of its peak (a step smoothed by the elastomer is
            at half its depth at the contact edge).
        rim_band: pixels, width of the rim compared with a candidate interior region.
    """

    marker_kernel: int = 11
    blur_sigma: float = 1.0
    threshold: float = 8.0
    relative_threshold: float = 0.3
    morphology_kernel: int = 3
    erode: float = 6.0
    erode_fraction: float = 0.45
    min_area: int = 20
    light_azimuth: float = float(np.deg2rad(90.0))
    plateau_fraction: float = 0.5
    rim_band: int = 5

    @property
    def height_settings(self) -> tuple:
        """The settings that shape the reconstructed gel height (the marker closing and the
        lights); the others only shape the mask."""
        return self.marker_kernel, self.light_azimuth

    def __post_init__(self):
        for name in ("marker_kernel", "morphology_kernel", "min_area", "rim_band"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name}: expected a positive integer number of pixels, got {value!r}")
        for name in ("erode", "erode_fraction"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"{name}: expected a non-negative number, got {getattr(self, name)!r}")
        for name in ("blur_sigma", "threshold", "relative_threshold"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"{name}: expected a positive number, got {getattr(self, name)!r}")
        if not np.isfinite(self.light_azimuth):
            raise ValueError(f"light_azimuth: expected a finite angle in rad, got {self.light_azimuth!r}")
        if not (np.isfinite(self.plateau_fraction) and 0 < self.plateau_fraction < 1):
            raise ValueError(f"plateau_fraction: expected a number in (0, 1), got {self.plateau_fraction!r}")


_CHANNEL_SUM = np.ones((1, 3), dtype=np.float32)


def _square(size: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))


def _clean(image: np.ndarray, reference: np.ndarray, config: ContactConfig) -> tuple[np.ndarray, np.ndarray]:
    closing = _square(config.marker_kernel)
    return (cv2.morphologyEx(image, cv2.MORPH_CLOSE, closing),
            cv2.morphologyEx(reference, cv2.MORPH_CLOSE, closing))


def _summed_difference(clean: np.ndarray, clean_reference: np.ndarray, config: ContactConfig) -> np.ndarray:
    summed = cv2.transform(cv2.absdiff(clean, clean_reference), _CHANNEL_SUM)  # (H, W) float32
    return cv2.GaussianBlur(summed, (0, 0), config.blur_sigma)


def difference(image: np.ndarray, reference: np.ndarray, config: ContactConfig) -> np.ndarray:
    """(H, W) float32, grey levels: blurred marker-free colour difference, summed over channels."""
    return _summed_difference(*_clean(image, reference, config), config)


@lru_cache(maxsize=8)
def _gradient_matrix(light_azimuth: float) -> np.ndarray:
    """(2, 3) float32: per-channel relative intensity change -> surface gradient (up to a scale).

    For a gentle slope g the diffuse term of light c changes by l_c . (g, 0), so the three
    channels' ratios to the reference are ``k * L g`` with L the lights' (3, 2) horizontal
    directions; the common gain k and the elevation only scale the result.
    """
    azimuths = light_azimuth + np.deg2rad([0.0, 120.0, 240.0])
    directions = np.stack([np.cos(azimuths), np.sin(azimuths)], axis=1)  # (3, 2)
    matrix = np.linalg.pinv(directions).astype(np.float32)
    matrix.flags.writeable = False
    return matrix


@lru_cache(maxsize=8)
def _poisson_denominator(shape: tuple[int, int]) -> np.ndarray:
    """(H, W) float32: eigenvalues of the 5-point Laplacian with Neumann borders in the DCT basis."""
    rows, columns = shape
    denominator = ((2 * np.cos(np.pi * np.arange(rows) / rows) - 2)[:, None]
                   + (2 * np.cos(np.pi * np.arange(columns) / columns) - 2)[None, :]).astype(np.float32)
    denominator[0, 0] = 1.0
    denominator.flags.writeable = False
    return denominator


def _half_height(clean: np.ndarray, clean_reference: np.ndarray, config: ContactConfig) -> np.ndarray:
    """(2 * (H // 4), 2 * (W // 4)) float32: the relative height on the about 2 x 2 binned grid."""
    rows, columns = clean.shape[:2]
    # the gradient is integrated on a grid binned about 2 x 2 (speed), of even size (cv2.dct)
    half = (max(2 * (columns // 4), 2), max(2 * (rows // 4), 2))
    small = cv2.resize(clean, half, interpolation=cv2.INTER_AREA).astype(np.float32)
    small_reference = cv2.resize(clean_reference, half, interpolation=cv2.INTER_AREA).astype(np.float32)
    ratio = small / np.maximum(small_reference, 1.0) - 1.0
    gradient = ratio @ _gradient_matrix(float(config.light_azimuth)).T  # (h, w, 2): d/dcolumn, d/drow
    gx, gy = gradient[..., 0], gradient[..., 1]
    divergence = np.empty(gx.shape, dtype=np.float32)
    divergence[:, 0] = gx[:, 0]
    divergence[:, 1:] = gx[:, 1:] - gx[:, :-1]
    divergence[0, :] += gy[0, :]
    divergence[1:, :] += gy[1:, :] - gy[:-1, :]
    spectrum = cv2.dct(divergence) / _poisson_denominator(divergence.shape)
    spectrum[0, 0] = 0.0
    height = cv2.idct(spectrum)
    height -= np.median(height[::2, ::2])  # the untouched gel, most of the image, at 0
    return height


def _upsampled(half_height: np.ndarray, shape: tuple) -> np.ndarray:
    """The binned height (from `_half_height`) at image resolution ``shape`` (H, W, ...)."""
    return cv2.resize(half_height, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)


def surface_height(image: np.ndarray, reference: np.ndarray, config: ContactConfig | None = None,
                   geometry: PadGeometry | None = None) -> np.ndarray:
    """(H, W) float32, relative units (deeper is larger, the untouched gel near 0): the gel's
    indentation recovered from the image by photometric stereo and Poisson integration."""
    geometry = geometry or PadGeometry()
    config = config or ContactConfig()
    image = check_image("image", image, geometry)
    reference = check_image("reference", reference, geometry)
    return _upsampled(_half_height(*_clean(image, reference, config), config), image.shape)


def binned_surface_height(image: np.ndarray, reference: np.ndarray, config: ContactConfig | None = None) -> np.ndarray:
    """(2 * (H // 4), 2 * (W // 4)) float32, relative units: ``surface_height`` on the grid it is
    integrated on (about 2 x 2 pixels per cell; (120, 160) for the Mini), before upsampling.
    ``image`` and ``reference`` are (H, W, 3) uint8 of any size (no geometry check)."""
    return prepare_pair(image, reference, config).binned_height


@dataclass(frozen=True)
class PreparedPair:
    """An image pair with its markers closed and the gel height reconstructed from it: the work
    the contact detector and the wrench CNN's input share (`prepare_pair`).

    Attributes:
        clean, clean_reference: (H, W, 3) uint8, the image and reference without markers.
        binned_height: ``binned_surface_height`` of the pair.
    """

    clean: np.ndarray
    clean_reference: np.ndarray
    binned_height: np.ndarray


def prepare_pair(image: np.ndarray, reference: np.ndarray, config: ContactConfig | None = None) -> PreparedPair:
    """Close the markers of an (H, W, 3) uint8 pair and reconstruct its gel height, once."""
    config = config or ContactConfig()
    clean, clean_reference = _clean(np.ascontiguousarray(image), np.ascontiguousarray(reference), config)
    return PreparedPair(clean, clean_reference, _half_height(clean, clean_reference, config))


def _fill_deeper_regions(filled: np.ndarray, height: np.ndarray, band: int) -> None:
    """Fill, in place, each region outside ``filled`` that lies deeper on average than the
    rim of ``filled`` around it (the flat inside of a contact whose rim is open); a region
    covering more than half the image is taken for the untouched gel."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(1 - filled, connectivity=4)
    element = _square(2 * band + 1)
    rows, columns = filled.shape
    for j in range(1, count):  # label 0: the pixels of ``filled``
        if stats[j, cv2.CC_STAT_AREA] > filled.size // 2:
            continue  # the untouched gel around the contacts
        x, y, w, h = stats[j, :4]
        x0, y0, x1, y1 = max(x - band, 0), max(y - band, 0), min(x + w + band, columns), min(y + h + band, rows)
        region = (labels[y0:y1, x0:x1] == j).astype(np.uint8)
        rim = (cv2.dilate(region, element) > 0) & (filled[y0:y1, x0:x1] > 0)
        window = height[y0:y1, x0:x1]
        if rim.any() and window[region > 0].mean() > window[rim].mean():
            filled[y0:y1, x0:x1][region > 0] = 1


def _plateaus(filled: np.ndarray, contours, height: np.ndarray, fraction: float) -> np.ndarray:
    """(H, W) uint8: per contact (within its bounding box), the connected pixels deeper than
    ``fraction`` of its peak height that touch it."""
    extra = np.zeros_like(filled)
    for contour in contours:
        x, y, w, h = cv2.boundingRect(contour)
        window, region = height[y:y + h, x:x + w], filled[y:y + h, x:x + w] > 0
        peak = window[region].max() if region.any() else 0.0
        if peak <= 0:
            continue
        deep = (window > fraction * peak).astype(np.uint8)
        _, labels = cv2.connectedComponents(deep)
        touching = np.unique(labels[region & (deep > 0)])
        extra[y:y + h, x:x + w] |= np.isin(labels, touching[touching > 0]).astype(np.uint8)
    return extra


def contact_mask(image, reference, geometry: PadGeometry | None = None,
                 config: ContactConfig | None = None, prepared: PreparedPair | None = None) -> np.ndarray:
    """(H, W) bool: pixels where the gel is in contact.

    Args:
        image, reference: (H, W, 3) uint8 RGB, the current and the untouched gel.
        geometry: expected image size (default: the GelSight Mini).
        config: detector parameters.
        prepared: ``prepare_pair(image, reference, config)`` when the caller has it already (for
            the wrench CNN's input), so that its work is not done twice; without it the gel
            height is reconstructed only when a contact is found.
    """
    geometry = geometry or PadGeometry()
    config = config or ContactConfig()
    image = check_image("image", image, geometry)
    reference = check_image("reference", reference, geometry)
    if prepared is None:
        clean, clean_reference = _clean(image, reference, config)
    elif prepared.clean.shape != image.shape:
        raise ValueError(f"prepared: made from images of shape {prepared.clean.shape}, the image is {image.shape}")
    else:
        clean, clean_reference = prepared.clean, prepared.clean_reference
    diff = _summed_difference(clean, clean_reference, config)
    count, labels = cv2.connectedComponents((diff > config.threshold).astype(np.uint8))
    peaks = np.zeros(count, dtype=np.float32)
    found = labels > 0  # np.maximum.at over these pixels only (it is slow per element)
    np.maximum.at(peaks, labels[found], diff[found])
    peaks[0] = np.inf  # background
    binary = (diff > config.relative_threshold * peaks[labels]).astype(np.uint8)
    element = _square(config.morphology_kernel)
    binary = cv2.morphologyEx(binary, cv2.MORPH_OPEN, element)
    binary = cv2.morphologyEx(binary, cv2.MORPH_CLOSE, element)
    contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    filled = np.zeros_like(binary)
    kept = [c for c in contours if cv2.contourArea(c) >= config.min_area]
    cv2.drawContours(filled, kept, -1, 1, thickness=cv2.FILLED)
    if not kept:
        return filled > 0
    half = _half_height(clean, clean_reference, config) if prepared is None else prepared.binned_height
    height = _upsampled(half, filled.shape)
    _fill_deeper_regions(filled, height, config.rim_band)
    plateaus = _plateaus(filled, kept, height, config.plateau_fraction)
    inside = cv2.distanceTransform(filled, cv2.DIST_L2, 5)  # (H, W) px to the region's edge
    count, labels = cv2.connectedComponents(filled)
    radius = np.zeros(count, dtype=np.float32)
    found = labels > 0
    np.maximum.at(radius, labels[found], inside[found])
    shrink = np.minimum(np.float32(config.erode), np.float32(config.erode_fraction) * radius[labels])
    return ((filled > 0) & (inside > shrink)) | (plateaus > 0)


def mask_points(mask: np.ndarray, geometry: PadGeometry, count: int, rng: np.random.Generator) -> np.ndarray:
    """(min(count, mask.sum()), 3) float64, m: contact pixels on the gel surface plane (z = 0,
    as an image alone does not give the depth), sensor frame; the pixels drawn by
    `pick_mask_cells`."""
    rows, columns = np.divmod(pick_mask_cells(mask, count, rng), geometry.width_px)
    xy = geometry.pixel_to_sensor(columns, rows)
    return np.column_stack([xy, np.zeros(len(xy))])


def true_mask_image(mask: np.ndarray, geometry: PadGeometry) -> np.ndarray:
    """(H, W) bool: a simulator mask on the height-map grid, upsampled to image pixels."""
    return np.repeat(np.repeat(np.asarray(mask, dtype=bool), geometry.ray_stride, 0), geometry.ray_stride, 1)


def iou(predicted: np.ndarray, truth: np.ndarray) -> float:
    """Intersection over union of two boolean masks (1 when both are empty)."""
    union = np.logical_or(predicted, truth).sum()
    return float(np.logical_and(predicted, truth).sum() / union) if union else 1.0

"""The one validation point for tactile images handed to the GelSight pipeline."""

from __future__ import annotations

import numpy as np

from tactile.gelsight.geometry import PadGeometry


def check_image(name: str, image, geometry: PadGeometry) -> np.ndarray:
    """``image`` as an (H, W, 3) uint8 RGB array of the pad's size, or ``ValueError`` naming ``name``."""
    if image is None:
        raise ValueError(f"{name}: missing; expected an ({geometry.height_px}, {geometry.width_px}, 3) uint8 RGB image")
    image = np.asarray(image)
    if image.ndim == 2 or (image.ndim == 3 and image.shape[-1] == 1):
        raise ValueError(f"{name}: expected a colour (H, W, 3) RGB image, got grayscale of shape {image.shape}")
    if image.shape != (geometry.height_px, geometry.width_px, 3):
        raise ValueError(f"{name}: expected shape ({geometry.height_px}, {geometry.width_px}, 3), got {image.shape}")
    if image.dtype != np.uint8:
        raise ValueError(f"{name}: expected dtype uint8 (8-bit RGB), got {image.dtype}")
    return image

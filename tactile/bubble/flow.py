"""Dense optical flow of the membrane's printed pattern against the reference image (OpenCV DIS)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PRESETS = ("ultrafast", "fast", "medium")
TEXTURE_RADIUS = 2  # px of the reduced image: half-width of the window of the local contrast


@dataclass(frozen=True)
class FlowConfig:
    """Settings of the dense flow.

    Attributes:
        scale: images are resized by this factor before the flow (0.5 halves 640x480 to 320x240);
            flows are returned in full-resolution pixels.
        preset: OpenCV DIS preset, one of ``PRESETS`` (speed against accuracy).
        warm_start: start each frame's flow from the previous frame's (a video stream).
        full_resolution: refine the flow down to the (scaled) image's own pixels. OpenCV's presets
            stop one or two octaves above them ("medium" at half resolution), which on a small
            contact averages the moving membrane with the still one around it: on the simulated
            160 x 120 presses the flow then reads contact motion at about half its size
            (``bench/bubble_flow_accuracy.py``). The flow then takes 2.5-4 times as long.
    """

    scale: float = 0.5
    preset: str = "medium"
    warm_start: bool = True
    full_resolution: bool = False

    def __post_init__(self):
        if not 0.1 <= self.scale <= 1.0:
            raise ValueError(f"flow scale: expected a factor in [0.1, 1], got {self.scale!r}")
        if self.preset not in PRESETS:
            raise ValueError(f"flow preset: expected one of {PRESETS}, got {self.preset!r}")
        for name in ("warm_start", "full_resolution"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"flow {name}: expected true or false, got {getattr(self, name)!r}")


def to_gray(color: np.ndarray, scale: float) -> np.ndarray:
    """(h, w) uint8 grey image of a (H, W, 3) uint8 BGR image, resized by ``scale``."""
    import cv2

    gray = cv2.cvtColor(color, cv2.COLOR_BGR2GRAY)
    if scale != 1.0:
        gray = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return gray


class DenseFlow:
    """Flow from a fixed reference image to each new image.

    Args:
        reference: (H, W, 3) uint8 BGR reference (contact-free) image.
        config: `FlowConfig`.
    """

    def __init__(self, reference: np.ndarray, config: FlowConfig = FlowConfig()):
        import cv2

        self.config = config
        self.shape = reference.shape[:2]
        self._reference = to_gray(reference, config.scale)
        preset = {"ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST, "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
                  "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}[config.preset]
        self._dis = cv2.DISOpticalFlow_create(preset)
        if config.full_resolution:
            self._dis.setFinestScale(0)
        self._previous: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the previous frame's flow (start of a new sequence)."""
        self._previous = None

    def warm_state(self):
        """The warm-start state (the previous frame's flow), to `restore` after a frame that must
        leave no trace in the stream (an invalid one)."""
        return self._previous

    def restore(self, state) -> None:
        """Put back a state from `warm_state`."""
        self._previous = state

    def gray(self, color: np.ndarray) -> np.ndarray:
        """(h, w) uint8: ``color`` as the flow sees it (grey, reduced by the scale)."""
        return to_gray(color, self.config.scale)

    @property
    def reference_gray(self) -> np.ndarray:
        """(h, w) uint8: the reference image as the flow sees it."""
        return self._reference

    def flow_of_gray(self, image: np.ndarray) -> np.ndarray:
        """(h, w, 2) float32 flow of a `gray` image, at the reduced scale, in reduced pixels."""
        initial = self._previous.copy() if (self.config.warm_start and self._previous is not None) else None
        flow = self._dis.calc(self._reference, image, initial)
        self._previous = flow
        return flow

    def __call__(self, color: np.ndarray) -> np.ndarray:
        """(h, w, 2) float32 flow at the reduced scale, in reduced pixels (x then y)."""
        return self.flow_of_gray(self.gray(color))

    def contrast(self, image: np.ndarray) -> np.ndarray:
        """(h, w) float32 grey levels: the local contrast (standard deviation over a small window)
        of a `gray` image; about zero where the printed pattern is not seen (a dark, saturated or
        covered image). Compute it once per image and sample it with `contrast_at`."""
        return local_contrast(image)

    def contrast_at(self, contrast: np.ndarray, pixels: np.ndarray) -> np.ndarray:
        """(P,) grey levels: a `contrast` map at full-resolution pixels (P, 2) (x, y)."""
        return bilinear(contrast, pixels * self.config.scale)

    def sample(self, flow: np.ndarray, pixels: np.ndarray) -> np.ndarray:
        """(P, 2) full-resolution px: the flow at full-resolution pixel positions (P, 2) (x, y)."""
        s = self.config.scale
        return bilinear(flow, pixels * s) / s


def bilinear(image: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """(P,) or (P, C): bilinear samples of an (H, W) or (H, W, C) array at (P, 2) (x, y) pixels.

    Positions are clamped to the image; pixel centres are at integer coordinates.
    """
    h, w = image.shape[:2]
    x = np.clip(pixels[:, 0], 0.0, w - 1.000001)
    y = np.clip(pixels[:, 1], 0.0, h - 1.000001)
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = x - x0, y - y0
    if image.ndim == 3:
        fx, fy = fx[:, None], fy[:, None]
    top = image[y0, x0] * (1 - fx) + image[y0, x0 + 1] * fx
    bottom = image[y0 + 1, x0] * (1 - fx) + image[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy


def local_contrast(gray: np.ndarray, radius: int = TEXTURE_RADIUS) -> np.ndarray:
    """(h, w) float32: the standard deviation of the grey levels over a (2r+1)^2 window at each pixel."""
    import cv2

    image = gray.astype(np.float32)
    size = (2 * radius + 1, 2 * radius + 1)
    mean = cv2.boxFilter(image, -1, size, borderType=cv2.BORDER_REFLECT)
    mean_square = cv2.boxFilter(image * image, -1, size, borderType=cv2.BORDER_REFLECT)
    return np.sqrt(np.maximum(mean_square - mean * mean, 0.0))

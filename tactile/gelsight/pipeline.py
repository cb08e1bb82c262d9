"""(image, reference, adjustment) -> ``TactileReading``: the GelSight Mini front end."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tactile.gelsight.adjustment import GelSightAdjustment, load_adjustment
from tactile.gelsight.contact import ContactConfig, contact_mask, mask_points, prepare_pair
from tactile.gelsight.geometry import PadGeometry
from tactile.gelsight.images import check_image
from tactile.gelsight.network import WrenchCNN, load_checkpoint
from tactile.reading import TactileReading

SENSOR = "gelsight_mini"
DATA = Path(__file__).resolve().parents[2] / "data" / "gelsight"
DEFAULT_CHECKPOINT = DATA / "wrench_cnn.pt"
DEFAULT_ADJUSTMENT = DATA / "adjustment.json"
# What a `tars train gelsight --out` folder (and ``data/gelsight``) holds for the pipeline.
MODEL_FILES = (DEFAULT_CHECKPOINT.name, DEFAULT_ADJUSTMENT.name)


def check_model_folder(folder) -> Path:
    """``folder`` as a Path if it holds ``MODEL_FILES``; otherwise a ValueError naming what it lacks."""
    folder = Path(folder)
    missing = [name for name in MODEL_FILES if not (folder / name).is_file()]
    if missing:
        raise ValueError(f"expected a folder holding {' and '.join(MODEL_FILES)} (`tars train gelsight --out`), "
                         f"got {str(folder)!r}, which lacks {' and '.join(missing)}")
    return folder


@dataclass
class GelSightPipeline:
    """Contact points by image differencing and the CNN wrench mapped by the linear adjustment.

    Attributes:
        model: the wrench CNN.
        adjustment: affine map from CNN outputs to calibrated wrenches.
        geometry: pad geometry (image size, pixel scale).
        contact: contact detector parameters.
        num_points: contact points sampled per reading.
    """

    model: WrenchCNN
    adjustment: GelSightAdjustment = field(default_factory=GelSightAdjustment.identity)
    geometry: PadGeometry = field(default_factory=PadGeometry)
    contact: ContactConfig = field(default_factory=ContactConfig)
    num_points: int = 64

    @classmethod
    def from_files(cls, checkpoint=DEFAULT_CHECKPOINT, adjustment=DEFAULT_ADJUSTMENT, **kwargs) -> "GelSightPipeline":
        """Load a checkpoint and an adjustment file (default: the shipped ones in ``data/gelsight``)."""
        model, _ = load_checkpoint(checkpoint)
        return cls(model, load_adjustment(adjustment), **kwargs)

    @classmethod
    def from_folder(cls, folder, **kwargs) -> "GelSightPipeline":
        """Load the checkpoint and adjustment of a `tars train gelsight --out` folder
        (``MODEL_FILES``); a folder missing either is refused (`check_model_folder`)."""
        folder = check_model_folder(folder)
        return cls.from_files(folder / MODEL_FILES[0], folder / MODEL_FILES[1], **kwargs)

    def read(self, image, reference, rng: np.random.Generator, pose=None, timestamp: float = 0.0) -> TactileReading:
        """One reading.

        Args:
            image, reference: (240, 320, 3) uint8 RGB, the current and the untouched gel.
            rng: picks ``num_points`` contact points from the contact mask.
            pose: (4, 4) world_from_sensor (identity when None).
            timestamp: s.

        Returns:
            ``TactileReading`` with points (N, 3) m on the gel plane, sensor frame, and the
            adjusted wrench (6,) N, N*m; no points (and the wrench still predicted) when the
            detector finds no contact.
        """
        image = check_image("image", image, self.geometry)
        reference = check_image("reference", reference, self.geometry)
        # The markers are closed and the gel height reconstructed once for the detector and
        # the CNN when the detector's height settings are the CNN's (the defaults it was
        # trained on); its mask settings may differ.
        shared = None
        if self.model.config.height_channel and self.contact.height_settings == ContactConfig().height_settings:
            shared = prepare_pair(image, reference, self.contact)
        mask = contact_mask(image, reference, self.geometry, self.contact, shared)
        points = mask_points(mask, self.geometry, self.num_points, rng)
        prediction = self.model.predict(image[None], reference[None],
                                        binned_heights=None if shared is None else shared.binned_height[None])
        wrench = self.adjustment.apply(prediction[0])
        return TactileReading(SENSOR, points, wrench, None, np.eye(4) if pose is None else pose, timestamp)

"""Simulated GelSight pads read through the sensor model: rendered image -> contact points, CNN wrench.

A ray-cast pad (`tactile.sim.gelsight_pad`) reads its contact straight from the geometry (the
oracle: the mask is the height map above a threshold, the wrench MuJoCo's). `GelSightSensing`
instead renders each pad's optical image from that height map (`tactile.gelsight.optics.render`,
the simulator's wrench moving the markers, the sensor noise drawn from the caller's generator)
and reads the image as the real sensor's is read (`tactile.gelsight.pipeline.GelSightPipeline`):
the contact mask from the image against the pad's reference image, up to ``num_points`` contact
points drawn from it on the gel plane (sensor frame, m, ``z = 0``: an image alone gives no
depth), and the shipped CNN's wrench through the linear adjustment.

The indentation rendered (``indentation``): ``"force"`` (the default) the one the taxel gel the
CNN learnt on would show under the simulator's normal force (`tactile.sim.gel_law`), or
``"penetration"`` MuJoCo's penetration of the box gel as the rays see it. The environments' box
gel sinks by an amount that depends on the pressed body's effective mass (about 7 N per mm on
Lift's objects, 19-22 N/mm on the handles), so its penetration shows the CNN a force 1.4-4x too
small on the handles; the taxel gel's law ties the depth to the force whatever is pressed.

References: one per pad, an image of the untouched gel with its own sensor noise, captured by
`capture_references` (the environments do so at every reset, the gripper open). A noise-free
reference would not do: the detector's marker closing raises a noisy image by several grey
levels (a 1.5-grey-level noise: 7.5 on average, summed over the channels, against a threshold
of 8), which against a clean reference reads as large false contacts.

An untouched pad (`read_untouched`) is read as its reference image itself, without rendering:
the reference minus itself is zero, so no contact points, and the wrench is the CNN's on that
pair, one constant (its inputs, the colour difference and the reconstructed gel height, are
zero whatever the reference), computed at the first capture. A rendered untouched frame differs
from this only by its own sensor noise: it too gives no contact points, and a CNN wrench within
a few 0.01 N of it (measured in ``tests/policy/test_gelsight_sensing.py``).

Importing this module imports torch and OpenCV.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from tactile.gelsight.optics import OpticalConfig, render, render_reference
from tactile.gelsight.pipeline import SENSOR, GelSightPipeline
from tactile.reading import TactileReading
from tactile.sim.gel_law import TaxelGelLaw
from tactile.sim.gelsight_pad import GelSightPad
from tactile.sim.gelsight_press import PRESS_PAD, PressConfig

INDENTATIONS = ("force", "penetration")


class GelSightSensing:
    """Reads simulated pads through the optical model, the contact detector and the wrench CNN.

    Args:
        pads: the pads, all of one image size and ``num_points``.
        optics: optical parameters of the rendering (default: the nominal Mini).
        pipeline: the image front end (default: the shipped CNN and adjustment in
            ``data/gelsight``, with the pads' geometry and ``num_points``).
        indentation: ``"force"`` or ``"penetration"``, what the image shows (module docstring).
        gel_law: the law ``"force"`` follows (default: the nominal law of the CNN's training
            presses, `PRESS_PAD` pressed by the press indenter's mass).
    """

    def __init__(self, pads: Sequence[GelSightPad], optics: OpticalConfig | None = None,
                 pipeline: GelSightPipeline | None = None, indentation: str = "force",
                 gel_law: TaxelGelLaw | None = None):
        if indentation not in INDENTATIONS:
            raise ValueError(f"indentation: expected one of {INDENTATIONS}, got {indentation!r}")
        pads = tuple(pads)
        if not pads or not all(isinstance(pad, GelSightPad) for pad in pads):
            raise ValueError(f"pads: expected one or more GelSightPad, got {[type(p).__name__ for p in pads]}")
        first = pads[0].config
        if pipeline is None:
            pipeline = GelSightPipeline.from_files(geometry=first.geometry, num_points=first.num_points)
        for pad in pads:
            if pad.config.geometry.image_shape != pipeline.geometry.image_shape \
                    or pad.config.num_points != pipeline.num_points:
                raise ValueError(f"pads: expected images of {pipeline.geometry.image_shape} pixels and "
                                 f"{pipeline.num_points} points (the pipeline's), got "
                                 f"{pad.config.geometry.image_shape} and {pad.config.num_points}")
        self.pads = pads
        self.optics = optics or OpticalConfig()
        self.pipeline = pipeline
        self.indentation = indentation
        self.gel_law = gel_law or TaxelGelLaw.of_pad(PRESS_PAD, PressConfig().mass)
        self.references: tuple[np.ndarray, ...] | None = None  # (H, W, 3) uint8 per pad
        self._untouched_wrench: np.ndarray | None = None  # (6,) N, N*m

    def capture_references(self, rng: np.random.Generator) -> None:
        """Render every pad's untouched gel as its reference image, the noise drawn by ``rng``."""
        self.references = tuple(render_reference(pad.config.geometry, self.optics, rng) for pad in self.pads)
        if self._untouched_wrench is None:  # no contact points, so ``rng`` draws nothing here
            self._untouched_wrench = self.pipeline.read(self.references[0], self.references[0], rng).wrench

    def _check_index(self, index: int) -> None:
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < len(self.pads):
            raise ValueError(f"index: expected a pad index in [0, {len(self.pads)}), got {index!r}")

    def _check(self, index: int) -> None:
        self._check_index(index)
        if self.references is None:
            raise ValueError("references: none captured yet; call capture_references(rng) with the gel untouched")

    def image(self, index: int, data: mujoco.MjData, rng: np.random.Generator) -> np.ndarray:
        """(H, W, 3) uint8 RGB: pad ``index``'s image at the current state, rendered from
        `height_map` and the simulator's wrench on it (sensor noise drawn by ``rng``)."""
        self._check(index)
        pad = self.pads[index]
        wrench = pad.wrench(data)
        return render(self.height_map(index, data, wrench), wrench, pad.config.geometry, self.optics, rng)

    def height_map(self, index: int, data: mujoco.MjData, wrench: np.ndarray | None = None) -> np.ndarray:
        """(R, C) m: the indentation pad ``index``'s image shows at the current state (``wrench``,
        (6,) N, N*m on the pad in its frame, is read from ``data`` when None). With ``"force"``
        the surface the rays see is moved along the pad normal until the gel law carries the
        simulator's normal force; where the rays see no penetration the gel is untouched."""
        self._check_index(index)
        pad = self.pads[index]
        return self.shown_indentation(index, pad.surface_depths(data), pad.wrench(data) if wrench is None else wrench)

    def shown_indentation(self, index: int, depths: np.ndarray, wrench: np.ndarray) -> np.ndarray:
        """`height_map` from pad ``index``'s surface depths (R, C) m (`GelSightPad.surface_depths`)
        and the simulator's wrench on it (6,) N, N*m."""
        self._check_index(index)
        wrench = np.asarray(wrench, dtype=np.float64)
        if wrench.shape != (6,) or not np.isfinite(wrench).all():
            raise ValueError(f"wrench: expected (6,) finite N, N*m, got shape {wrench.shape}")
        pad = self.pads[index]
        geometry = pad.config.geometry
        if self.indentation == "penetration" or not np.any(depths > pad.config.contact_threshold):
            return np.clip(depths, 0.0, geometry.gel_thickness)
        pitch = geometry.ray_stride * geometry.metres_per_pixel
        indentation = self.gel_law.indentation_for_force(depths, -float(wrench[2]), pitch)
        return np.minimum(indentation, geometry.gel_thickness)

    def read(self, index: int, data: mujoco.MjData, rng: np.random.Generator) -> TactileReading:
        """Pad ``index``'s reading at the current state: its rendered image against its reference.
        ``rng`` draws the sensor noise, then picks the contact points. Points (N, 3) m on the gel
        plane, sensor frame, N <= ``num_points`` (0 when the detector finds no contact); wrench
        (6,) N, N*m, the adjusted CNN prediction; stamped with ``data.time``."""
        image = self.image(index, data, rng)
        return self.pipeline.read(image, self.references[index], rng, self.pads[index].pose(data), float(data.time))

    def read_untouched(self, index: int, data: mujoco.MjData) -> TactileReading:
        """Pad ``index``'s reading when nothing touches it: its reference read against itself (no
        contact points, the CNN's wrench on that pair), stamped with ``data.time``."""
        self._check(index)
        return TactileReading(SENSOR, np.zeros((0, 3)), self._untouched_wrench, None,
                              self.pads[index].pose(data), float(data.time))

"""The taxel gel's force law on a height map, and the indentation it gives a known normal force.

The wrench CNN learnt its force from presses on the taxel gel (`tactile.sim.gelsight_pad`,
``gel_model="taxels"``): a grid of spring taxels whose spherical tops (radius R) sit on the gel
surface. A rigid object whose surface lies ``d(x)`` below the gel plane (m, positive into the
gel) presses the taxel at ``t`` by ``max_x [d(x) - s(|x - t|)]``, ``s(r) = R - sqrt(R^2 - r^2)``
the sag of the taxel's top at a distance r from its centre: the grey dilation of ``d`` by the
sphere. The normal force is the taxels' springs summed: ``kappa * sum max(0, dilated) * cell``
with ``kappa`` N/m^3, the springs' stiffness per unit area. With the nominal ``kappa`` of the
press dataset's gel and no fitted parameter this law gives its presses' normal force within
about 6% of their range (`tests/tactile/test_gel_law.py`), where the indented volume alone is
off by 23%.

MuJoCo's contact on the environments' box gel does not follow any such law: its penetration for a
given force scales with the effective mass of the body pressed (7 N per mm on Lift's objects,
19-22 N/mm on the handles). `indentation_for_force` gives instead the indentation the taxel gel
would show under the simulator's force: the object's surface moved along the pad normal by the
one offset whose dilated profile carries that force, which is what the gel would do (a rigid
object pressed further in). `tactile.sim.gelsight_sensing` renders that.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from tactile.sim.gelsight_pad import GelSightPadConfig


@dataclass(frozen=True)
class TaxelGelLaw:
    """A taxel gel's normal-force law.

    Attributes:
        stiffness: N/m^3, the taxels' spring stiffness per unit area of gel.
        taxel_radius: m, radius of the taxels' spherical tops.
    """

    stiffness: float
    taxel_radius: float

    def __post_init__(self):
        for name in ("stiffness", "taxel_radius"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"{name}: expected a positive finite number, got {value!r}")

    @classmethod
    def of_pad(cls, config: GelSightPadConfig, mass: float) -> "TaxelGelLaw":
        """The nominal law of a taxel pad pressed by a body of ``mass`` kg: each taxel in MuJoCo's
        direct form ``solref = (-k, -b)`` with impedance ``d`` pushes ``mass k / (1 - d)`` N/m,
        spread over ``taxel_spacing**2``."""
        if config.gel_model != "taxels":
            raise ValueError(f"config: expected a taxel gel (gel_model='taxels'), got {config.gel_model!r}")
        if isinstance(mass, bool) or not (isinstance(mass, (int, float)) and np.isfinite(mass) and mass > 0):
            raise ValueError(f"mass: expected a positive mass in kg, got {mass!r}")
        dmin, dmax = config.taxel_solimp[:2]
        if dmin != dmax:  # k / (1 - d) is the spring only where the impedance is constant
            raise ValueError(f"config.taxel_solimp: expected a constant impedance (dmin == dmax), got {dmin}, {dmax}")
        spring = mass * -config.taxel_solref[0] / (1.0 - dmax)  # N/m per taxel
        return cls(stiffness=spring / config.taxel_spacing**2, taxel_radius=config.taxel_radius)

    def spread(self, depths: np.ndarray, pitch: float) -> np.ndarray:
        """(R, C) m: how far each cell's taxel is pressed by a surface ``depths`` (R, C) m below the
        gel plane (-inf where there is no surface), on a square grid of ``pitch`` m."""
        depths = checked_grid(depths, pitch)
        reach = int(np.floor(self.taxel_radius / pitch))
        offsets = np.arange(-reach, reach + 1) * pitch
        r2 = np.add.outer(offsets**2, offsets**2)
        sag = np.where(r2 <= self.taxel_radius**2, self.taxel_radius - np.sqrt(np.maximum(self.taxel_radius**2 - r2, 0.0)),
                       np.inf)
        return ndimage.grey_dilation(depths, structure=-sag, mode="constant", cval=-np.inf)

    def force(self, depths: np.ndarray, pitch: float) -> float:
        """N: the normal force of a surface ``depths`` (R, C) m below the gel plane."""
        return self.stiffness * pitch**2 * float(np.maximum(self.spread(depths, pitch), 0.0).sum())

    def indentation_for_force(self, depths: np.ndarray, normal_force: float, pitch: float) -> np.ndarray:
        """(R, C) m, >= 0: the height map of the surface ``depths`` (R, C) m (signed, -inf where
        none) moved along the pad normal until this law carries ``normal_force`` N. Zero
        everywhere when the force is not positive or there is no surface."""
        depths = checked_grid(depths, pitch)
        if not np.isfinite(normal_force):
            raise ValueError(f"normal_force: expected a finite force in N, got {normal_force!r}")
        spread = self.spread(depths, pitch)
        finite = np.sort(spread[np.isfinite(spread)])[::-1]
        if normal_force <= 0 or finite.size == 0:
            return np.zeros_like(depths)
        # The force of offset c, F(c) = kappa pitch^2 sum max(0, spread + c), is piecewise linear
        # and increasing in c (a constant passes through the dilation): with the k deepest taxels
        # pressed, c = (target - their sum) / k, valid where exactly those k are pressed.
        target = normal_force / (self.stiffness * pitch**2)
        counts = np.arange(1, finite.size + 1)
        offsets = (target - np.cumsum(finite)) / counts
        below = np.append(finite[1:], -np.inf)
        pressed = finite + offsets > 0  # true at k = 1, where finite + offset is the target
        valid = np.flatnonzero(pressed & (below + offsets <= 0))
        offset = offsets[valid[0] if valid.size else np.flatnonzero(pressed)[-1]]  # else: rounding at a kink
        return np.maximum(depths + offset, 0.0)


def checked_grid(depths, pitch: float) -> np.ndarray:
    """``depths`` as a float (R, C) array of metres or -inf, and ``pitch`` a positive length in m;
    anything else raises a ``ValueError`` naming the argument."""
    depths = np.asarray(depths, dtype=np.float64)
    if depths.ndim != 2 or np.isnan(depths).any() or np.isposinf(depths).any():
        raise ValueError(f"depths: expected an (R, C) array of m (-inf where there is no surface), got shape "
                         f"{depths.shape}{' with NaN or +inf' if depths.ndim == 2 else ''}")
    if isinstance(pitch, bool) or not (isinstance(pitch, (int, float)) and np.isfinite(pitch) and pitch > 0):
        raise ValueError(f"pitch: expected a positive grid spacing in m, got {pitch!r}")
    return depths

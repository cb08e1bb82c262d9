"""MuJoCo simulations of tactile sensors.

Submodules are imported on first use so that ``import tactile.sim`` stays free of MuJoCo:
``tactile.sim.gelsight_pad`` (the GelSight Mini pad), ``tactile.sim.gelsight_press``
(a single indenter pressed onto a pad, used to make datasets) and
``tactile.sim.gelsight_sensing`` (a simulated pad read through the GelSight image path: the
rendered image, the contact detector and the wrench CNN).
"""

import importlib

_EXPORTS = {
    "GelSightPad": "tactile.sim.gelsight_pad",
    "GelSightPadConfig": "tactile.sim.gelsight_pad",
    "PadFrame": "tactile.sim.gelsight_pad",
    "attach_gelsight_pad": "tactile.sim.gelsight_pad",
    "frame_from_height_map": "tactile.sim.gelsight_pad",
    "GelSightSensing": "tactile.sim.gelsight_sensing",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'tactile.sim' has no attribute {name!r}")

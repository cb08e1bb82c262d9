"""The GelSight Mini: optical model, contact points from images, the wrench CNN, the reading pipeline.

Submodules load on first use (OpenCV and torch are heavy): ``geometry``, ``optics``,
``markers``, ``contact``, ``dataset``, ``network``, ``training``, ``baseline``,
``evaluation``, ``pipeline``, ``commands``.
"""

import importlib

_EXPORTS = {
    "PadGeometry": "tactile.gelsight.geometry",
    "OpticalConfig": "tactile.gelsight.optics",
    "Randomization": "tactile.gelsight.optics",
    "render": "tactile.gelsight.optics",
    "render_reference": "tactile.gelsight.optics",
    "ContactConfig": "tactile.gelsight.contact",
    "contact_mask": "tactile.gelsight.contact",
    "WrenchCNN": "tactile.gelsight.network",
    "load_checkpoint": "tactile.gelsight.network",
    "GelSightPipeline": "tactile.gelsight.pipeline",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'tactile.gelsight' has no attribute {name!r}")

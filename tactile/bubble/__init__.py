"""The soft-bubble front end: RGB-D + pressure frames to membrane displacements to a reading.

``BubbleSensor.from_recording(open_recording(path), load_sensor(json))`` is the entry point.
Needs OpenCV (the ``vision`` extra) for images and flow, imported only when used.
"""

from tactile.bubble.description import ForceTorqueMount, SensorDescription, SensorDescriptionError, load_sensor
from tactile.bubble.flow import FlowConfig
from tactile.bubble.lifting import LiftConfig, Observation
from tactile.bubble.mesh_fit import DomeFit, fit_reference_mesh
from tactile.bubble.recording import Recording, RecordingError, open_recording
from tactile.bubble.sensor import (BubbleFrame, BubbleSensor, FrontEndConfig, InvalidFrameError, QualityConfig,
                                   reading_from_estimate)

__all__ = ["BubbleFrame", "BubbleSensor", "DomeFit", "InvalidFrameError", "QualityConfig",
           "FlowConfig", "ForceTorqueMount", "FrontEndConfig", "LiftConfig",
           "Observation", "Recording", "RecordingError", "SensorDescription", "SensorDescriptionError",
           "fit_reference_mesh", "load_sensor", "open_recording", "reading_from_estimate"]

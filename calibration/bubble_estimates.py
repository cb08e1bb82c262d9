"""Running a calibrated soft bubble over a whole recording: per-frame wrenches and pressures."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calibration.bubble import Calibration
from calibration.errors import error_table


@dataclass(frozen=True)
class EstimateTable:
    """Per-frame estimates of one recording (F frames, M vertices), mesh frame.

    Attributes:
        frames: (F,) int. t_s: (F,) s. wrench: (F, 6) N, N*m. contact_area: (F,) m^2.
        normal_pressure: (F, M) Pa. contact_normal: (F, 3) unit, pressure-weighted normal of the
            contact (mesh z where there is none). truth: (F, 3) N ground-truth force, or None.
        vertices: (M, 3) m reference mesh. triangles: (T, 3).
    """

    frames: np.ndarray
    t_s: np.ndarray
    wrench: np.ndarray
    contact_area: np.ndarray
    normal_pressure: np.ndarray
    contact_normal: np.ndarray
    truth: np.ndarray | None
    vertices: np.ndarray
    triangles: np.ndarray

    def errors(self, rows=None) -> dict:
        """`error_table` of the net force against the truth (requires ground truth)."""
        if self.truth is None:
            raise ValueError("the recording has no ground truth")
        return error_table(self.wrench[:, :3], self.truth, rows, normals=self.contact_normal)


def estimate_recording(recording, description, calibration: Calibration, progress: bool = True) -> EstimateTable:
    """Run the calibrated front end over every frame of a recording, in order.

    Args:
        recording: an opened `tactile.bubble.Recording` (any number of frames).
        description: the `SensorDescription` (its F/T mount is replaced by the calibration's).
        calibration: the `Calibration`.
        progress: show a tqdm progress bar.
    """
    from tactile.bubble.sensor import BubbleSensor

    description = calibration.sensor_description(description)
    sensor = BubbleSensor.from_recording(recording, description, calibration.config.reference_frames,
                                         stiffness=calibration.stiffness, poisson=calibration.poisson,
                                         sparsity=calibration.sparsity, config=calibration.front_end_config())
    pressures = description.pressure_pa(recording.column(description.pressure_column))
    n = recording.n_frames
    wrench, area = np.zeros((n, 6)), np.zeros(n)
    pressure = np.zeros((n, sensor.model.n_vertices))
    normals = np.zeros((n, 3))
    rows = range(n)
    if progress:
        from tqdm import tqdm

        rows = tqdm(rows, desc=f"estimating {recording.directory.name}", unit="frame")
    for row in rows:
        frame = recording.frames[row]
        estimate = sensor.estimate(recording.color(frame), recording.depth(frame, description.depth_unit_m),
                                   float(pressures[row]))
        wrench[row], area[row], pressure[row] = estimate.wrench, estimate.contact_area, estimate.normal_pressure
        normals[row] = estimate.contact_normal
    truth = None
    mount = description.force_torque
    if mount is not None and recording.has_columns(mount.columns[:3]):
        truth = mount.forces_in_sensor(np.column_stack([recording.column(c) for c in mount.columns[:3]]))
    return EstimateTable(frames=recording.frames.copy(), t_s=recording.times.copy(), wrench=wrench,
                         contact_area=area, normal_pressure=pressure, contact_normal=normals, truth=truth,
                         vertices=np.asarray(sensor.model.vertices), triangles=np.asarray(sensor.model.triangles))

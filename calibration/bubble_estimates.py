"""Running a calibrated soft bubble over whole recordings: per-frame wrenches and pressures, and
the pooled errors against ground truth that the demo and the benchmarks report.

The shipped simulated presses (``data/recordings/sim-<indenter>-<k>``) are split one way
everywhere (`simulated_split`): the first press of each indenter calibrates, the others are
held out.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calibration.bubble import Calibration
from calibration.errors import error_table

SIM_INDENTERS = ("sphere", "cylinder", "box_edge", "plate", "irregular")  # the shipped presses' indenters


@dataclass(frozen=True)
class EstimateTable:
    """Per-frame estimates of one recording (F frames, M vertices), mesh frame.

    Invalid frames (those the front end could not see, `tactile.bubble.QualityConfig`) carry NaN
    in every estimated column and are left out of every error.

    Attributes:
        frames: (F,) int. t_s: (F,) s. wrench: (F, 6) N, N*m. contact_area: (F,) m^2.
        normal_pressure: (F, M) Pa. contact_normal: (F, 3) unit, pressure-weighted normal of the
            contact (mesh z where there is none). truth: (F, 3) N ground-truth force, or None.
        vertices: (M, 3) m reference mesh. triangles: (T, 3).
        valid: (F,) bool, the front end's verdict. seen: (F,) share of the membrane measured.
        reasons: (F,) why each invalid frame is invalid ("" for valid ones).
        converged: (F,) bool, False where the sparse solver stopped at its sweep bound.
        reference_frames: the frame numbers averaged as the reference.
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
    valid: np.ndarray | None = None
    seen: np.ndarray | None = None
    reasons: tuple = ()
    converged: np.ndarray | None = None
    reference_frames: tuple = ()

    def __post_init__(self):
        n = len(self.frames)
        if self.valid is None:
            object.__setattr__(self, "valid", np.ones(n, dtype=bool))
        if self.seen is None:
            object.__setattr__(self, "seen", np.ones(n))
        if not self.reasons:
            object.__setattr__(self, "reasons", ("",) * n)
        if self.converged is None:
            object.__setattr__(self, "converged", np.ones(n, dtype=bool))

    @property
    def valid_rows(self) -> np.ndarray:
        """(V,) int, the rows of the valid frames."""
        return np.flatnonzero(self.valid)

    def errors(self, rows=None) -> dict:
        """`error_table` of the net force against the truth over the valid frames among ``rows``
        (default all; requires ground truth)."""
        if self.truth is None:
            raise ValueError("the recording has no ground truth")
        rows = np.arange(len(self.frames)) if rows is None else np.asarray(rows, dtype=np.int64)
        rows = rows[self.valid[rows]]
        if len(rows) == 0:
            raise ValueError("frames: no valid frame to compare with the ground truth")
        return error_table(self.wrench[:, :3], self.truth, rows, normals=self.contact_normal)


def estimate_recording(recording, description, calibration: Calibration, progress: bool = True) -> EstimateTable:
    """Run the calibrated front end over every frame of a recording, in order.

    Args:
        recording: an opened `tactile.bubble.Recording` (any number of frames).
        description: the `SensorDescription` (its F/T mount is replaced by the calibration's).
        calibration: the `Calibration`.
        progress: show a progress bar.
    """
    sensor = calibration.calibrated_sensor(recording, description)
    description = sensor.description
    pressures = description.pressure_pa(recording.column(description.pressure_column))
    n = recording.n_frames
    wrench, area = np.zeros((n, 6)), np.zeros(n)
    pressure = np.zeros((n, sensor.model.n_vertices))
    normals = np.zeros((n, 3))
    valid, seen, converged, reasons = np.ones(n, dtype=bool), np.ones(n), np.ones(n, dtype=bool), [""] * n
    rows = range(n)
    if progress:
        from tactile.progress import progress_bar

        rows = progress_bar(rows, desc=f"estimating {recording.directory.name}", unit="frame")
    for row in rows:
        frame = recording.frames[row]
        result = sensor.process(recording.color(frame), recording.depth(frame, description.depth_unit_m),
                                float(pressures[row]))
        valid[row], seen[row], reasons[row] = result.valid, result.quality.score, result.quality.reason
        estimate = result.estimate
        if estimate is None:
            wrench[row], area[row], pressure[row], normals[row] = np.nan, np.nan, np.nan, np.nan
            continue
        wrench[row], area[row], pressure[row] = estimate.wrench, estimate.contact_area, estimate.normal_pressure
        normals[row] = estimate.contact_normal
        converged[row] = estimate.converged
    truth = None
    mount = description.force_torque
    if mount is not None and recording.has_columns(mount.columns[:3]):
        truth = mount.forces_in_sensor(np.column_stack([recording.column(c) for c in mount.columns[:3]]))
    return EstimateTable(frames=recording.frames.copy(), t_s=recording.times.copy(), wrench=wrench,
                         contact_area=area, normal_pressure=pressure, contact_normal=normals, truth=truth,
                         vertices=np.asarray(sensor.model.vertices), triangles=np.asarray(sensor.model.triangles),
                         valid=valid, seen=seen, reasons=tuple(reasons), converged=converged,
                         reference_frames=tuple(int(recording.frames[r]) for r in calibration.reference_rows(recording)))


def simulated_split(recordings_dir) -> tuple[list[Path], list[Path]]:
    """The shipped simulated presses under ``recordings_dir``: the calibration presses (the
    first of each indenter, ``SIM_INDENTERS`` order) and the held-out others (sorted)."""
    recordings_dir = Path(recordings_dir)
    fitting = [recordings_dir / f"sim-{name}-0" for name in SIM_INDENTERS]
    held_out = sorted(p for p in recordings_dir.glob("sim-*") if p.is_dir() and p not in fitting)
    return fitting, held_out


def pooled_errors(tables) -> dict:
    """`error_table` of the net force over the valid frames of several `EstimateTable`s together,
    split along each frame's estimated contact normal (requires ground truth)."""
    valid = [t.valid for t in tables]
    return error_table(np.concatenate([t.wrench[v, :3] for t, v in zip(tables, valid)]),
                       np.concatenate([t.truth[v] for t, v in zip(tables, valid)]),
                       normals=np.concatenate([t.contact_normal[v] for t, v in zip(tables, valid)]))


def model_only_estimates(recording_dirs, calibration: Calibration, model_for=None) -> list:
    """Net forces of the calibrated FEM (its membrane model and sparsity, force-scaled where the
    calibration says, and its refit) fed the simulator's own displacements and pressure (no camera) on the
    simulator's mesh, warm-started frame to frame as the sensor runs: per simulated recording,
    (estimated (F, 3) N, true (F, 3) N, estimated contact normals (F, 3)) over all its frames.
    ``model_for(ground truth)`` builds the `fem.BubbleModel` of a recording instead of the
    calibration's (a bench's model with the simulator's own rest shape, say)."""
    from tactile.bubble.sensor import force_scaled_sparsity
    from tactile.sim.bubble_recording import read_ground_truth

    refit = calibration.front_end_config().refit
    presses = []
    for directory in recording_dirs:
        ground = read_ground_truth(directory)
        model = (calibration.membrane_model(ground.reference_vertices, ground.triangles, ground.rim,
                                            reference_pressure_pa=float(ground.reference_pressure_pa))
                 if model_for is None else model_for(ground))
        previous, estimates = None, []
        for k in range(len(ground.t_s)):
            delta_p = float(ground.pressure_pa[k] - ground.reference_pressure_pa)
            sparsity = force_scaled_sparsity(calibration.sparsity, calibration.reference_force_n, previous)
            previous = model.estimate(ground.displacements[k], delta_p, sparsity=sparsity, initial=previous,
                                      debias=refit)
            estimates.append(previous)
        presses.append((np.array([e.net_force for e in estimates]), ground.net_wrench[:, :3],
                        np.array([e.contact_normal for e in estimates])))
    return presses


def model_only_errors(recording_dirs, calibration: Calibration, model_for=None) -> dict:
    """`model_only_estimates` of simulated recordings, pooled as `pooled_errors` pools them
    (`error_table` split along each frame's estimated contact normal)."""
    estimated, truth, normals = (np.concatenate(part) for part in zip(*model_only_estimates(
        recording_dirs, calibration, model_for)))
    return error_table(estimated, truth, normals=normals)

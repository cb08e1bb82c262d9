"""Calibration of a soft bubble: stiffness E*t, Poisson ratio and sparsity from F/T frames.

The three membrane parameters are fitted by minimising a robust (Huber) error of the net
contact force over at most ``max_frames`` frames with ground truth. Where the sensor
description marks the wrist F/T mount as nominal (``calibrate_mount``), its rotation into
the mesh frame and its force bias are fitted too (weighted Kabsch inside every evaluation)
and reported apart from the three parameters.

Search (bounded and deterministic): the sparsity is parametrised as ``lambda * E`` (m, the
displacement scale below which forces are treated as noise). For every Poisson ratio of a
grid the direct estimate (lambda = 0) is scanned over a log grid of stiffness; then for every
non-zero sparsity of a grid the stiffness grid is scanned at the best Poisson ratio; the best
point is refined by golden-section search on log stiffness and re-checked over the Poisson
grid. Displacements are measured once per frame; only the FEM estimate is repeated.

Membrane model (``CalibrationConfig.membrane``): the search runs on the linear membrane
(the default), on the geometrically nonlinear one (`fem.nonlinear`), or on both over the same
frames ("auto"), keeping the model with the lower loss; the calibration records which
(``parameters.membrane``; files without it are linear). The nonlinear model's search is
repeated at every rest-height ratio of ``CalibrationConfig.rest_height_ratios`` (the
stress-free shape the reference dome was inflated from, `fem.geometry.lowered_dome`; the
default, 1 alone, takes the reference as unstressed), and the ratio with the lower loss is
kept and recorded (``parameters.rest_height_ratio``).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from calibration.errors import error_table
from calibration.io import read_json
from fem.model import MEMBRANES
from fem.rest_shape import RestShapeError
from tactile import fields
from tactile.files import portable_path, write_json_atomic
from tactile.progress import progress_bar

FORMAT_VERSION = 1
KIND = "bubble_calibration"
GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
STIFFNESS_RANGE = (10.0, 1.0e5)  # N/m, E*t of any membrane a soft bubble is made of (latex: ~800)
MAX_SPARSITY_SCALE_M = 0.1  # m: lambda * E*t beyond the bubble's own size thresholds every force away
MEMBRANE_CHOICES = MEMBRANES + ("auto",)  # CalibrationConfig.membrane: a model, or "auto" (the better fit)
PARAMETER_KEYS = ("stiffness_n_per_m", "poisson", "sparsity_m2_per_n", "membrane",  # a file's "parameters"
                  "sparsity_reference_force_n", "rest_height_ratio")


@dataclass(frozen=True)
class CalibrationConfig:
    """Settings of a bubble calibration (saved with it).

    Attributes:
        reference_frames: rows of each recording averaged as the contact-free reference.
        stiffness_bounds: (low, high) N/m, bounds of E * t.
        stiffness_steps: points of the log-spaced stiffness grid.
        poisson_grid: Poisson ratios tried, each in [0, 0.5].
        sparsity_scales_m: values of ``lambda * E`` tried, m (0 = the direct estimate).
        refine_steps: golden-section steps on log stiffness around the best grid point.
        huber_n: N, Huber threshold of the net-force error (vector norm per frame).
        min_frames: fewest frames accepted. max_frames: most frames accepted.
        min_contact_frames: fewest frames with contact accepted.
        contact_displacement_m: a frame is in contact when at least ``contact_vertices``
            vertices move more than this (a single outlier does not make a contact).
        contact_vertices: see ``contact_displacement_m``.
        membrane: the membrane model fitted: "linear" (default), "nonlinear" (`fem.nonlinear`)
            or "auto" (both, on the same frames; the one with the lower Huber loss is kept,
            linear on a tie).
        rest_height_ratios: the nonlinear model's rest shapes tried, each the reference dome
            lowered to that share of its height (`fem.geometry.lowered_dome`), in (0, 1]; 1
            takes the reference as unstressed. Each ratio gets the whole search; the lowest
            loss is kept.
        force_scaled_sparsity: record a reference force, the median true |F| of the fitting
            frames in contact, so that sensors built from the calibration scale each frame's
            lambda to the force's size (`tactile.bubble.sensor`, force-scaled sparsity). The fit
            itself, and the report's fitting-frame errors, are at the fixed lambda either way;
            the report's other frames are streamed through the sensor, so at the scaled one.
    """

    reference_frames: tuple[int, ...] = (0,)
    stiffness_bounds: tuple[float, float] = (200.0, 20000.0)
    stiffness_steps: int = 6
    poisson_grid: tuple[float, ...] = (0.3, 0.4, 0.5)
    sparsity_scales_m: tuple[float, ...] = (0.0, 1.0e-3, 3.0e-3, 1.0e-2)
    refine_steps: int = 5
    huber_n: float = 0.3
    min_frames: int = 5
    max_frames: int = 20
    min_contact_frames: int = 3
    contact_displacement_m: float = 1.0e-3
    contact_vertices: int = 3
    membrane: str = field(default="linear", metadata={"choices": MEMBRANE_CHOICES})
    force_scaled_sparsity: bool = False
    rest_height_ratios: tuple[float, ...] = (1.0,)

    def __post_init__(self):
        if self.membrane not in MEMBRANE_CHOICES:
            raise ValueError(f"membrane: expected one of {MEMBRANE_CHOICES}, got {self.membrane!r}")
        if not self.reference_frames or not all(
                isinstance(r, (int, np.integer)) and not isinstance(r, bool) and r >= 0 for r in self.reference_frames):
            raise ValueError(f"reference_frames: expected one or more rows >= 0, got {self.reference_frames!r}")
        # Within the ranges `Calibration.load` accepts: a fit never writes a file it cannot read back.
        low, high = self.stiffness_bounds
        if not STIFFNESS_RANGE[0] <= low < high <= STIFFNESS_RANGE[1]:
            raise ValueError(f"stiffness_bounds: expected {STIFFNESS_RANGE[0]:g} <= low < high <= "
                             f"{STIFFNESS_RANGE[1]:g} N/m, got {self.stiffness_bounds}")
        if any(not 0.0 <= nu <= 0.5 for nu in self.poisson_grid) or not self.poisson_grid:
            raise ValueError(f"poisson_grid: expected values in [0, 0.5], got {self.poisson_grid}")
        if any(not 0.0 <= s <= MAX_SPARSITY_SCALE_M for s in self.sparsity_scales_m) or not self.sparsity_scales_m:
            raise ValueError(f"sparsity_scales_m: expected values in [0, {MAX_SPARSITY_SCALE_M:g}] m, got "
                             f"{self.sparsity_scales_m}")
        if not self.rest_height_ratios or any(not 0.0 < r <= 1.0 for r in self.rest_height_ratios):
            raise ValueError(f"rest_height_ratios: expected one or more values in (0, 1], got "
                             f"{self.rest_height_ratios}")
        if self.membrane == "linear" and self.rest_height_ratios != (1.0,):
            raise ValueError(f"rest_height_ratios: the linear membrane has no rest shape; expected (1.0,) with "
                             f"membrane 'linear', got {self.rest_height_ratios}")
        if self.stiffness_steps < 2 or self.huber_n <= 0 or not 1 <= self.min_frames <= self.max_frames:
            raise ValueError(f"calibration config: stiffness_steps >= 2, huber_n > 0 N, "
                             f"1 <= min_frames <= max_frames; got {self}")

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>", name: str = "config") -> "CalibrationConfig":
        """Validate a saved config section; ``ValueError`` naming ``source`` and the field."""
        data = fields.mapping(source, name, data)
        fields.known_keys(source, name, data, [f.name for f in dataclasses.fields(cls)])
        try:
            return cls(**{key: tuple(value) if isinstance(value, list) else value for key, value in data.items()})
        except (TypeError, ValueError) as error:
            raise fields.FieldError(f"{source}: {name}: {error}") from error


@dataclass(frozen=True)
class Calibration:
    """A fitted bubble calibration.

    Attributes:
        sensor: name of the sensor description it belongs to.
        stiffness: E * t, N/m. poisson: dimensionless. sparsity: lambda, m^2/N.
        membrane: the membrane model the parameters belong to, one of `fem.model.MEMBRANES`
            ("linear" for files that do not say).
        reference_force_n: N, force-scaled sparsity's reference force (`tactile.bubble.sensor`), or
            None (files without it: the same lambda on every frame).
        rest_height_ratio: the nonlinear membrane's rest shape, the reference dome lowered to
            this share of its height (`fem.geometry.lowered_dome`); None for the linear model
            and for files without it (the nonlinear reference then unstressed).
        mount: the F/T mount used for ground truth (fitted when ``mount_fitted``), or None.
        mount_fitted: whether rotation and bias were calibrated here.
        config: the `CalibrationConfig`. front_end: the front end's settings (dict).
        data: the recordings and frame rows it was fitted on (with the frame numbers of those
            rows, and of the reference rows: ``reference_frames``).
        report: fit report (per-axis errors on fitting and other frames, timings, mesh fit).
        command: the command line that produced it.
        source: the file it was read from (for messages).
    """

    sensor: str
    stiffness: float
    poisson: float
    sparsity: float
    mount: object
    mount_fitted: bool
    config: CalibrationConfig
    front_end: dict
    data: list
    report: dict = field(default_factory=dict)
    command: str = ""
    membrane: str = "linear"
    reference_force_n: float | None = None
    rest_height_ratio: float | None = None
    source: str = field(default="<calibration>", compare=False)

    def __post_init__(self):
        if self.membrane not in MEMBRANES:
            raise ValueError(f"membrane: expected one of {MEMBRANES}, got {self.membrane!r}")
        if self.reference_force_n is not None and not (math.isfinite(self.reference_force_n)
                                                       and self.reference_force_n > 0):
            raise ValueError(f"reference_force_n: expected a force > 0 N or None, got {self.reference_force_n!r}")
        if self.rest_height_ratio is not None and (self.membrane != "nonlinear" or not 0.0 < self.rest_height_ratio <= 1):
            raise ValueError(f"rest_height_ratio: expected None, or a share in (0, 1] with the nonlinear membrane; got "
                             f"{self.rest_height_ratio!r} with the {self.membrane} one")

    def sensor_parameters(self) -> dict:
        """The keyword parameters of `tactile.bubble.BubbleSensor.from_reference` (and
        ``from_recording``) that this calibration fixes: stiffness, poisson, sparsity, membrane,
        its rest-height ratio, force-scaled sparsity's reference force and the front end's config."""
        return {"stiffness": self.stiffness, "poisson": self.poisson, "sparsity": self.sparsity,
                "membrane": self.membrane, "rest_height_ratio": self.rest_height_ratio,
                "reference_force_n": self.reference_force_n, "config": self.front_end_config()}

    def membrane_model(self, vertices, triangles, boundary=None, reference_pressure_pa: float | None = None):
        """The calibrated `fem.BubbleModel` on a given reference mesh (vertices (M, 3) m,
        triangles (T, 3) int, rim indices ``boundary``): its membrane model, E*t and Poisson
        ratio, and the nonlinear one's rest shape (the sparsity is the estimate's, ``self.sparsity``).

        A nonlinear calibration about an equilibrium reference (``front_end.lift.equilibrium_reference``)
        takes the rest shape that the reference's gauge pressure (``reference_pressure_pa``, absolute,
        less the recorded ambient) inflates to the given mesh at the recorded rest E*t and Poisson
        ratio (`fem.rest_shape`): the given mesh must be an inflation's equilibrium, as a simulator's
        reference is (a sensor builds its own equilibrium mesh instead, `tactile.bubble.BubbleSensor`)."""
        from fem import BubbleModel, validation
        from fem.rest_shape import inflated_rest_shape

        lift = self.front_end_config().lift
        if self.membrane != "nonlinear" or not lift.equilibrium_reference:
            return BubbleModel(vertices, triangles, boundary, stiffness=self.stiffness, poisson=self.poisson,
                               membrane=self.membrane, rest_height_ratio=self.rest_height_ratio)
        if reference_pressure_pa is None:
            raise ValueError(f"reference_pressure_pa: {self.source} is about an equilibrium reference; give the "
                             "reference's absolute pressure, Pa")
        gauge = lift.reference_gauge_pa(reference_pressure_pa)
        vertices, triangles, rim = validation.membrane_mesh(vertices, triangles, boundary)
        rest = inflated_rest_shape(vertices, triangles, rim, lift.rest_stiffness_n_per_m, lift.rest_poisson,
                                   gauge).vertices
        return BubbleModel(vertices, triangles, rim, stiffness=self.stiffness, poisson=self.poisson,
                           membrane="nonlinear", rest_vertices=rest, reference_gauge=gauge)

    def reference_frame_numbers(self) -> list[int] | None:
        """The frame numbers of the reference frames, which a recording estimated with this
        calibration must hold; None when the file does not tell them (then the reference rows
        ``config.reference_frames`` are taken as rows of any recording).

        Calibrations record them (``data[k]["reference_frames"]``); for older files they follow
        from the fitting recordings when their rows were their frame numbers."""
        recorded = [entry.get("reference_frames") for entry in self.data]
        if self.data and all(r is not None for r in recorded) and all(r == recorded[0] for r in recorded):
            return [int(r) for r in recorded[0]]
        if self.data and all(entry.get("rows") == entry.get("frames") for entry in self.data):
            return [int(r) for r in self.config.reference_frames]
        return None

    def reference_rows(self, recording) -> list[int]:
        """The rows of ``recording`` that hold this calibration's reference frames.

        Raises:
            ValueError: naming the calibration file and the frames it wants that the recording
                lacks (a trimmed recording: estimate it with a calibration whose reference is in it).
        """
        numbers = self.reference_frame_numbers()
        if numbers is None:
            rows = [int(r) for r in self.config.reference_frames]
            if max(rows) >= recording.n_frames:
                raise ValueError(f"{self.source}: reference_frames: rows {rows} are not all in the "
                                 f"{recording.n_frames} frames of {recording.directory}")
            return rows
        frames = recording.frames
        present = set(frames.tolist())
        missing = [n for n in numbers if n not in present]
        if missing:
            raise ValueError(f"{self.source}: reference_frames: the calibration's reference frame(s) {missing} are not "
                             f"in {recording.directory} (frames {int(frames.min())}-{int(frames.max())}); a trimmed "
                             "recording has no contact-free reference of this calibration")
        return [int(np.flatnonzero(frames == n)[0]) for n in numbers]

    def to_dict(self) -> dict:
        parameters = {"stiffness_n_per_m": self.stiffness, "poisson": self.poisson,
                      "sparsity_m2_per_n": self.sparsity, "membrane": self.membrane}
        if self.reference_force_n is not None:
            parameters["sparsity_reference_force_n"] = self.reference_force_n
        if self.rest_height_ratio is not None:
            parameters["rest_height_ratio"] = self.rest_height_ratio
        return {"format_version": FORMAT_VERSION, "kind": KIND, "sensor": self.sensor,
                "parameters": parameters,
                "force_torque_mount": None if self.mount is None else {**self.mount.to_dict(),
                                                                       "fitted": self.mount_fitted},
                "config": asdict(self.config), "front_end": self.front_end, "data": self.data,
                "report": self.report, "command": self.command}

    def save(self, path) -> Path:
        """Write the calibration JSON atomically."""
        return write_json_atomic(path, self.to_dict())

    @classmethod
    def load(cls, path) -> "Calibration":
        """Read and validate a calibration JSON as strictly as a sensor description: every field's
        type and physical range, the F/T mount (a proper rotation, finite 3-vector biases), the
        front-end and fit settings (unknown fields refused). ``ValueError`` naming the file and
        the field."""
        from tactile.bubble.description import ForceTorqueMount
        from tactile.bubble.sensor import FrontEndConfig

        source = str(path)
        data = read_json(path, "bubble calibration")
        if data.get("kind") != KIND or data.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"{path}: not a bubble calibration of format version {FORMAT_VERSION} "
                             f"(kind {data.get('kind')!r}, version {data.get('format_version')!r})")
        fields.known_keys(source, "", data, ("format_version", "kind", "sensor", "parameters", "force_torque_mount",
                                             "config", "front_end", "data", "report", "command"))
        parameters = fields.mapping(source, "parameters", fields.required(source, "", data, "parameters"))
        fields.known_keys(source, "parameters", parameters, PARAMETER_KEYS)
        stiffness = fields.number(source, "parameters.stiffness_n_per_m",
                                  fields.required(source, "parameters", parameters, "stiffness_n_per_m"),
                                  *STIFFNESS_RANGE, "N/m")
        poisson = fields.number(source, "parameters.poisson", fields.required(source, "parameters", parameters,
                                                                               "poisson"), 0.0, 0.5)
        sparsity = fields.number(source, "parameters.sparsity_m2_per_n",
                                 fields.required(source, "parameters", parameters, "sparsity_m2_per_n"), 0.0,
                                 MAX_SPARSITY_SCALE_M / stiffness, "m^2/N (lambda * E*t at most "
                                 f"{MAX_SPARSITY_SCALE_M:g} m)")
        reference_force = parameters.get("sparsity_reference_force_n")  # absent: a fixed lambda
        if reference_force is not None:
            reference_force = fields.number(source, "parameters.sparsity_reference_force_n", reference_force,
                                            0.0, None, "N", low_open=True)
        rest_height_ratio = parameters.get("rest_height_ratio")  # absent: an unstressed (or linear) reference
        if rest_height_ratio is not None:
            rest_height_ratio = fields.number(source, "parameters.rest_height_ratio", rest_height_ratio, 0.0, 1.0,
                                              "(share of the reference's height)", low_open=True)
        mount_data = data.get("force_torque_mount")
        mount, fitted = None, False
        if mount_data is not None:
            mount_data = fields.mapping(source, "force_torque_mount", mount_data)
            fitted = fields.boolean(source, "force_torque_mount.fitted", mount_data.get("fitted", False))
            mount = ForceTorqueMount.from_dict({**mount_data, "calibrate_mount": False}, source, "force_torque_mount",
                                               fields.FieldError)
        config = CalibrationConfig.from_dict(fields.required(source, "", data, "config"), source, "config")
        membrane = parameters.get("membrane", "linear")  # files before the nonlinear membrane: linear
        if membrane not in MEMBRANES:
            raise fields.FieldError(f"{source}: parameters.membrane: expected one of {MEMBRANES}, got "
                                    f"{membrane!r}"[:200])
        if config.membrane not in ("auto", membrane):
            raise fields.FieldError(f"{source}: parameters.membrane: {membrane!r}, but the fit's config.membrane "
                                    f"asked for {config.membrane!r}")
        if rest_height_ratio is not None and (membrane != "nonlinear" or rest_height_ratio not in
                                              [float(r) for r in config.rest_height_ratios]):
            raise fields.FieldError(f"{source}: parameters.rest_height_ratio: {rest_height_ratio!r}, but the fit "
                                    f"searched the {membrane} membrane at rest_height_ratios "
                                    f"{list(config.rest_height_ratios)}")
        if config.force_scaled_sparsity != (reference_force is not None):
            raise fields.FieldError(f"{source}: parameters.sparsity_reference_force_n: "
                                    f"{'missing' if reference_force is None else 'present'}, but the fit's "
                                    f"config.force_scaled_sparsity is {config.force_scaled_sparsity}")
        front_end = fields.mapping(source, "front_end", fields.required(source, "", data, "front_end"))
        FrontEndConfig.from_dict(front_end, source, "front_end")
        entries = fields.required(source, "", data, "data")
        if not isinstance(entries, list):
            raise fields.FieldError(f"{source}: data: expected a list of fitting recordings, got {entries!r}"[:200])
        for k, entry in enumerate(entries):
            entry = fields.mapping(source, f"data[{k}]", entry)
            for key in ("rows", "frames", "reference_frames"):
                value = entry.get(key, [])
                if not isinstance(value, list) or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0
                                                          for v in value):
                    raise fields.FieldError(f"{source}: data[{k}].{key}: expected a list of integers >= 0, "
                                            f"got {value!r}"[:200])
            if "rows" in entry and "frames" in entry and len(entry["rows"]) != len(entry["frames"]):
                raise fields.FieldError(f"{source}: data[{k}]: rows and frames differ in length")
        report = data.get("report", {})
        fields.mapping(source, "report", report)
        calibration = cls(sensor=fields.string(source, "sensor", fields.required(source, "", data, "sensor")),
                          stiffness=stiffness, poisson=poisson, sparsity=sparsity, mount=mount, mount_fitted=fitted,
                          config=config, front_end=front_end, data=entries, report=report,
                          command=str(data.get("command", "")), membrane=membrane, reference_force_n=reference_force,
                          rest_height_ratio=rest_height_ratio, source=source)
        return calibration

    def sensor_description(self, description):
        """The description with this calibration's F/T mount (unchanged when it has none)."""
        return description if self.mount is None else description.with_force_torque(self.mount)

    def calibrated_sensor(self, recording, description):
        """The calibrated `tactile.bubble.BubbleSensor` on ``recording``'s reference frames
        (`reference_rows`), with ``description``'s F/T mount replaced by this calibration's
        (`sensor_description`; the sensor's ``description``)."""
        from tactile.bubble.sensor import BubbleSensor

        return BubbleSensor.from_recording(recording, self.sensor_description(description),
                                           self.reference_rows(recording), **self.sensor_parameters())

    def front_end_config(self):
        from tactile.bubble.sensor import FrontEndConfig

        return FrontEndConfig.from_dict(self.front_end, self.source, "front_end")


def reference_inflation(recording, description, rows, lift) -> tuple[np.ndarray, object, float]:
    """``(points (P, 3) m, DomeFit, gauge Pa)``: what the stress-free dome's fit reads from a recording's
    reference rows (of frames.csv): their median depth's surface points and the dome fitted to them
    (`tactile.bubble.mesh_fit.reference_surface`), and their mean pressure as a gauge pressure
    (``lift``: a `LiftConfig`, whose ambient pressure it subtracts)."""
    from tactile.bubble.mesh_fit import median_depth, reference_surface

    rows = [int(r) for r in rows]
    depth = median_depth([recording.depth(recording.frames[r], description.depth_unit_m) for r in rows])
    pressure = float(np.mean(description.pressure_pa(recording.column(description.pressure_column))[rows]))
    points, dome = reference_surface(description, depth, recording.ray_x, recording.ray_y)
    return points, dome, lift.reference_gauge_pa(pressure)


def _preferred_rest_stiffness(recording, description, config: CalibrationConfig, front_end) -> tuple[float, dict]:
    """E*t N/m at which the first recording's reference depth is best fitted by an inflated stress-free
    dome (`tactile.bubble.mesh_fit.preferred_rest_stiffness`), and the misfit of every value tried."""
    from tactile.bubble.mesh_fit import preferred_rest_stiffness

    points, dome, gauge = reference_inflation(recording, description, config.reference_frames, front_end.lift)
    return preferred_rest_stiffness(description, points, dome, gauge, front_end.lift.rest_poisson)


def fit_mount(estimated: np.ndarray, raw: np.ndarray, huber: float, iterations: int = 30):
    """Rotation R and bias b with ``estimated ~ R (raw - b)``, robustly (Huber IRLS on Kabsch).

    Args:
        estimated: (n, 3) N, estimated net forces, mesh frame.
        raw: (n, 3) N, raw F/T forces.
        huber: N, Huber threshold.
    Returns:
        ``(R (3, 3), b (3,) N, residual norms (n,) N)``.
    """
    weights = np.ones(len(raw))
    for _ in range(iterations):
        w = weights / weights.sum()
        mean_e, mean_r = w @ estimated, w @ raw
        cross = ((raw - mean_r) * w[:, None]).T @ (estimated - mean_e)  # (3, 3)
        u, _, vt = np.linalg.svd(cross)
        flip = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
        rotation = vt.T @ flip @ u.T
        bias = mean_r - rotation.T @ mean_e
        residual = np.linalg.norm(estimated - (raw - bias) @ rotation.T, axis=1)
        updated = np.minimum(1.0, huber / np.maximum(residual, 1e-12))
        if np.allclose(updated, weights, atol=1e-6):
            break
        weights = updated
    return rotation, bias, residual


def huber_loss(residual: np.ndarray, delta: float) -> float:
    """Mean Huber loss, N^2, of residual norms (n,) N."""
    small = residual <= delta
    return float(np.mean(np.where(small, 0.5 * residual**2, delta * (residual - 0.5 * delta))))


@dataclass
class MeasuredFrames:
    """The calibration frames of one recording, measured once.

    Attributes:
        model: the `fem.BubbleModel` on the recording's reference mesh (its parameters are
            replaced during the search).
        observations: list of n `tactile.bubble.Observation` (raw displacements, m).
        delta_p: (n,) Pa, pressure change from the reference.
        raw_forces: (n, 3) N, the raw F/T forces (before the mount's rotation and bias).
        mesh_fit: the `DomeFit` of the reference mesh, or None.
    """

    model: object
    observations: list
    delta_p: np.ndarray
    raw_forces: np.ndarray
    mesh_fit: object = None


def _measure(recording, description, rows, reference_frames, front_end, progress):
    """Flow + lifting of a recording up to its last calibration row (sequential, as a stream).

    Returns ``(MeasuredFrames of the valid rows, the valid rows, [(frame, reason)] of the invalid
    ones)``: a frame the front end cannot see (see `tactile.bubble.QualityConfig`) is left out of
    the fit, never fitted as zero force."""
    from tactile.bubble.sensor import BubbleSensor

    # an equilibrium reference's model carries its rest dome and gauge (a nonlinear one; the search rebuilds it)
    membrane = "nonlinear" if front_end.lift.equilibrium_reference else "linear"
    sensor = BubbleSensor.from_recording(recording, description, reference_frames, config=front_end, membrane=membrane)
    wanted = set(int(r) for r in rows)
    observations, invalid = {}, []
    for row in range(max(wanted) + 1):
        frame = recording.frames[row]
        observation = sensor.observe(recording.color(frame), recording.depth(frame, description.depth_unit_m))
        if row in wanted:
            if observation.quality.valid:
                observations[row] = observation
            else:
                invalid.append((int(frame), observation.quality.reason))
        if progress is not None:
            progress.update(1)
    pressure = description.pressure_pa(recording.column(description.pressure_column))
    raw = np.column_stack([recording.column(c) for c in description.force_torque.columns[:3]])
    rows = np.asarray(sorted(observations), dtype=np.int64)
    return (MeasuredFrames(sensor.model, [observations[r] for r in rows],
                           pressure[rows] - sensor.reference_pressure_pa, raw[rows], sensor.mesh_fit), rows, invalid)


class _Objective:
    """Net forces and robust loss of the calibration frames for given parameters (cached)."""

    def __init__(self, sources: list, mount, fit_mount_too: bool, huber: float, refit: str | None = None):
        self.sources, self.mount, self.fit_mount_too, self.huber = sources, mount, fit_mount_too, huber
        self.refit = refit
        self.raw = np.concatenate([s.raw_forces for s in sources])
        self._models, self._fills, self._warm, self._cache = {}, {}, {}, {}
        self.evaluations = 0

    def _model(self, k: int, stiffness: float, poisson: float):
        from tactile.bubble.lifting import ZeroForceFill

        key = (k, stiffness, poisson)
        if key not in self._models:
            self._models[key] = self.sources[k].model.with_parameters(stiffness=stiffness, poisson=poisson)
        if key not in self._fills:
            model = self._models[key]
            self._fills[key] = ZeroForceFill(model.K, model.rim)
        return self._models[key], self._fills[key]

    def net_forces(self, stiffness: float, poisson: float, scale_m: float) -> np.ndarray:
        """(n, 3) N, net forces of all calibration frames."""
        forces = []
        for k, source in enumerate(self.sources):
            model, fill = self._model(k, stiffness, poisson)
            for j, observation in enumerate(source.observations):
                warm_key = (k, j, stiffness, poisson)
                initial = self._warm.get(warm_key) if scale_m > 0 else None
                delta_p = float(source.delta_p[j])
                estimate = model.estimate(fill(observation, model.pressure_load(delta_p)), delta_p,
                                          sparsity=scale_m / stiffness, initial=initial, debias=self.refit)
                if scale_m > 0:
                    self._warm[warm_key] = estimate
                forces.append(estimate.net_force)
        return np.array(forces)

    def __call__(self, stiffness: float, poisson: float, scale_m: float) -> float:
        key = (round(stiffness, 9), poisson, scale_m)
        if key not in self._cache:
            self.evaluations += 1
            try:
                estimated = self.net_forces(stiffness, poisson, scale_m)
            except RestShapeError:  # an inflated rest shape (`fem.rest_shape`) does not exist at these parameters
                self._cache[key] = (math.inf, self.mount.rotation, self.mount.force_bias,
                                    np.full((len(self.raw), 3), np.nan))
                return math.inf
            if self.fit_mount_too:
                rotation, bias, residual = fit_mount(estimated, self.raw, self.huber)
            else:
                rotation, bias = self.mount.rotation, self.mount.force_bias
                residual = np.linalg.norm(estimated - (self.raw - bias) @ rotation.T, axis=1)
            self._cache[key] = (huber_loss(residual, self.huber), rotation, bias, estimated)
        return self._cache[key][0]

    def details(self, stiffness: float, poisson: float, scale_m: float):
        self(stiffness, poisson, scale_m)
        return self._cache[(round(stiffness, 9), poisson, scale_m)]


def _golden_log(function, low: float, high: float, steps: int) -> float:
    """Golden-section search of ``function(x)`` over log x in [low, high]; returns the best x seen."""
    a, b = math.log(low), math.log(high)
    c, d = b - GOLDEN * (b - a), a + GOLDEN * (b - a)
    fc, fd = function(math.exp(c)), function(math.exp(d))
    best = (fc, c) if fc <= fd else (fd, d)
    for _ in range(steps):
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - GOLDEN * (b - a)
            fc = function(math.exp(c))
        else:
            a, c, fc = c, d, fd
            d = a + GOLDEN * (b - a)
            fd = function(math.exp(d))
        best = min(best, (fc, c), (fd, d))
    return math.exp(best[1])


def contact_frames(measured: list, config: CalibrationConfig) -> np.ndarray:
    """(n,) bool over the frames of ``measured`` (`MeasuredFrames`, in order): those in contact,
    at least ``config.contact_vertices`` vertices moving more than ``config.contact_displacement_m``."""
    moving = np.concatenate([[np.sum(np.linalg.norm(o.displacements, axis=1) > config.contact_displacement_m)
                              for o in m.observations] for m in measured])
    return moving >= config.contact_vertices


def fit_parameters(measured: list, mount, config: CalibrationConfig, progress: bool = False,
                   membrane: str = "linear", rest_height_ratio: float | None = None, refit: str | None = None):
    """The search of the module docstring over measured frames, for one membrane model.

    Args:
        measured: `MeasuredFrames` of one or more recordings.
        mount: the nominal `ForceTorqueMount`; fitted too when ``mount.calibrate``.
        config: the search's settings (its ``membrane`` and ``rest_height_ratios`` are not read
            here: see `fit_membrane`).
        membrane: the membrane model searched, one of `fem.model.MEMBRANES` (the measured
            frames' models are rebuilt with it).
        rest_height_ratio: the nonlinear model's rest shape (`fem.BubbleModel`), or None for
            the measured models' own.
        refit: the sparse estimates' refit (`tactile.bubble.FrontEndConfig.refit`), None for none.
    Returns:
        ``(stiffness N/m, poisson, sparsity scale lambda*E m, loss N^2, rotation (3, 3), bias (3,) N,
        estimated net forces (n, 3) N, contact frame count, evaluations)``.
    Raises:
        ValueError: when fewer than ``config.min_contact_frames`` frames show contact.
    """
    total = sum(len(m.observations) for m in measured)
    n_contact = int(np.sum(contact_frames(measured, config)))
    if n_contact < config.min_contact_frames:
        raise ValueError(f"frames: only {n_contact} of {total} calibration frames show contact ({config.contact_vertices} "
                         f"vertices moving more than {config.contact_displacement_m * 1e3:.2g} mm); at least "
                         f"{config.min_contact_frames} are needed")
    if membrane not in MEMBRANES:
        raise ValueError(f"membrane: expected one of {MEMBRANES}, got {membrane!r}")
    measured = [dataclasses.replace(m, model=m.model.with_parameters(membrane=membrane,
                                                                     rest_height_ratio=rest_height_ratio))
                for m in measured]
    objective = _Objective(measured, mount, mount.calibrate, config.huber_n, refit)
    low, high = config.stiffness_bounds
    grid = np.exp(np.linspace(math.log(low), math.log(high), config.stiffness_steps))
    candidates = []
    sparse_scales = [s for s in config.sparsity_scales_m if s > 0.0]
    if 0.0 in config.sparsity_scales_m:
        for poisson in config.poisson_grid:
            candidates += [(objective(e, poisson, 0.0), e, poisson, 0.0) for e in grid]
    best_poisson = min(candidates)[2] if candidates else config.poisson_grid[-1]
    for scale in progress_bar(sparse_scales, desc="sparsity grid", disable=not progress):
        candidates += [(objective(e, best_poisson, scale), e, best_poisson, scale) for e in grid]
    _, stiffness, poisson, scale = min(candidates)
    index = int(np.argmin(np.abs(np.log(grid) - math.log(stiffness))))
    lower, upper = grid[max(index - 1, 0)], grid[min(index + 1, len(grid) - 1)]
    stiffness = _golden_log(lambda e: objective(e, poisson, scale), lower, upper, config.refine_steps)
    poisson = min(config.poisson_grid, key=lambda nu: objective(stiffness, nu, scale))
    loss, rotation, bias, estimated = objective.details(stiffness, poisson, scale)
    if not math.isfinite(loss):
        raise ValueError(f"stiffness_bounds: at no E*t in {config.stiffness_bounds} N/m and Poisson ratio in "
                         f"{config.poisson_grid} does a rest shape inflate to the reference (`fem.rest_shape`)")
    return stiffness, poisson, scale, loss, rotation, bias, estimated, n_contact, objective.evaluations


def fit_membrane(measured: list, mount, config: CalibrationConfig, progress: bool = False,
                 refit: str | None = None):
    """`fit_parameters` for the membrane model ``config.membrane`` names, or for each of
    `fem.model.MEMBRANES` on the same frames when it is "auto", keeping the lowest Huber loss
    (the first, linear, on a tie); the nonlinear model at each of ``config.rest_height_ratios``
    (the first on a tie); every fit with the sparse estimates' ``refit``.

    Returns:
        ``(membrane, rest_height_ratio, the chosen fit's fit_parameters tuple, candidates)``:
        ``rest_height_ratio`` None for the linear model; ``candidates`` ``{label: {"membrane",
        "rest_height_ratio", "huber_loss_n2", "vector_rmse_n" (N, net force against the F/T
        through that fit's mount), "stiffness_n_per_m", "poisson", "sparsity_scale_m",
        "evaluations"}}`` for every fit, labelled by its membrane (and ratio, when several).
    """
    names = MEMBRANES if config.membrane == "auto" else (config.membrane,)
    raw = np.concatenate([m.raw_forces for m in measured])
    searches = [(name, None) if name == "linear" else (name, float(ratio))
                for name in names for ratio in (config.rest_height_ratios if name == "nonlinear" else (None,))]
    several = len(config.rest_height_ratios) > 1
    # measured models with a rest shape of their own (an equilibrium reference) keep it: no ratio replaces it
    own_rest = all(m.model.rest_vertices is not None and m.model.rest_height_ratio is None for m in measured)
    if own_rest:
        searches = [(name, None) for name, _ in searches]
    fits, candidates = {}, {}
    for name, ratio in searches:
        label = f"{name} at rest height {ratio:g}" if ratio is not None and several else name
        fit = fits[label] = fit_parameters(measured, mount, config, progress, membrane=name, rest_height_ratio=ratio,
                                           refit=refit)
        stiffness, poisson, scale, loss, rotation, bias, estimated, _, evaluations = fit
        residual = np.linalg.norm(estimated - (raw - bias) @ rotation.T, axis=1)
        candidates[label] = {"membrane": name, "rest_height_ratio": ratio, "huber_loss_n2": float(loss),
                             "vector_rmse_n": float(np.sqrt(np.mean(residual**2))),
                             "stiffness_n_per_m": float(stiffness), "poisson": float(poisson),
                             "sparsity_scale_m": float(scale), "evaluations": int(evaluations)}
    chosen = min(candidates, key=lambda label: fits[label][3])
    return candidates[chosen]["membrane"], candidates[chosen]["rest_height_ratio"], fits[chosen], candidates


def calibrate(sources, description, config: CalibrationConfig = CalibrationConfig(), front_end=None,
              progress: bool = False, command: str = "") -> Calibration:
    """Fit stiffness, Poisson ratio and sparsity (and the F/T mount where nominal), and the
    membrane model when ``config.membrane`` is "auto" (`fit_membrane`).

    Args:
        sources: list of ``(recording, rows)``: opened `tactile.bubble.Recording` objects and the
            frames.csv rows of each used for fitting (at most ``config.max_frames`` in all).
        description: the `tactile.bubble.SensorDescription` (must have a force_torque section).
        config: the search's settings. front_end: a `tactile.bubble.FrontEndConfig` (default one);
            the fit estimates every frame with its ``refit``, as the calibrated sensor will.
        progress: show progress bars. command: the command line, stored with the result.
    Returns:
        the `Calibration`, whose report holds the fitting-frame errors and the fit time.
    Raises:
        ValueError: too few or too many frames, too few valid frames or frames with contact, no
            ground truth. Invalid frames (the front end could not see them) are left out of the
            fit and listed in ``report["invalid_frames"]``.
    """
    from tactile.bubble.sensor import FrontEndConfig

    front_end = FrontEndConfig() if front_end is None else front_end
    if description.force_torque is None:
        raise ValueError(f"{description.source}: has no force_torque section; calibration needs F/T ground truth")
    sources = [(recording, np.unique(np.asarray(rows, dtype=np.int64))) for recording, rows in sources]
    total = sum(len(rows) for _, rows in sources)
    if total < config.min_frames:
        raise ValueError(f"frames: {total} calibration frames given, at least {config.min_frames} are needed")
    if total > config.max_frames:
        raise ValueError(f"frames: {total} calibration frames given, at most {config.max_frames} are allowed")
    for recording, rows in sources:
        if rows.min() < 0 or rows.max() >= recording.n_frames:
            raise ValueError(f"frames: rows {rows.tolist()} outside the {recording.n_frames} frames of "
                             f"{recording.directory}")
    start = time.perf_counter()
    rest_scan = None
    if front_end.lift.equilibrium_reference:
        if config.rest_height_ratios != (1.0,):
            raise ValueError(f"rest_height_ratios: expected none with lift.equilibrium_reference (its rest shape is the "
                             f"fitted stress-free dome), got {config.rest_height_ratios}")
        if not front_end.lift.rest_stiffness_n_per_m > 0:
            chosen, rest_scan = _preferred_rest_stiffness(sources[0][0], description, config, front_end)
            front_end = dataclasses.replace(front_end, lift=dataclasses.replace(front_end.lift,
                                                                                rest_stiffness_n_per_m=chosen))
    bar = None
    if progress:
        bar = progress_bar(total=sum(int(rows.max()) + 1 for _, rows in sources), desc="measuring", unit="frame")
    results = [_measure(recording, description, rows, config.reference_frames, front_end, bar)
               for recording, rows in sources]
    if bar is not None:
        bar.close()
    measured = [result[0] for result in results]
    invalid = [{"recording": portable_path(recording.directory), "frame": frame, "reason": reason}
               for (recording, _), result in zip(sources, results) for frame, reason in result[2]]
    sources = [(recording, result[1]) for (recording, _), result in zip(sources, results)]
    valid_total = sum(len(rows) for _, rows in sources)
    if valid_total < config.min_frames:
        raise ValueError(f"frames: only {valid_total} of {total} calibration frames are valid (the front end could not "
                         f"see the others), at least {config.min_frames} are needed")
    membrane, rest_height_ratio, fit, candidates = fit_membrane(measured, description.force_torque, config, progress,
                                                                front_end.refit)
    stiffness, poisson, scale, loss, rotation, bias, estimated, n_contact, _ = fit
    evaluations = sum(c["evaluations"] for c in candidates.values())
    fit_seconds = time.perf_counter() - start
    from tactile.bubble.description import ForceTorqueMount

    mount = description.force_torque
    fitted = ForceTorqueMount(columns=mount.columns, rotation=rotation, force_bias=bias,
                              torque_bias=mount.torque_bias, calibrate=False)
    truth = (fitted if mount.calibrate else mount).forces_in_sensor(np.concatenate([m.raw_forces for m in measured]))
    report = {"fit_seconds": fit_seconds, "evaluations": evaluations, "huber_loss_n2": loss,
              "contact_frames": n_contact, "fitting_frames": error_table(estimated, truth),
              "mesh_fit": [m.mesh_fit.to_dict() for m in measured],
              "sparsity_scale_m": scale, "invalid_frames": invalid, "membrane_candidates": candidates}
    if rest_scan is not None:
        report["rest_stiffness_depth_rms_m"] = {f"{e:g}": rms for e, rms in rest_scan.items()}
    if mount.calibrate:
        angle = math.degrees(math.acos(np.clip((np.trace(rotation @ mount.rotation.T) - 1) / 2, -1, 1)))
        report["mount_rotation_from_nominal_deg"] = angle
    reference = list(config.reference_frames)
    data = [{"recording": portable_path(recording.directory), "rows": rows.tolist(),
             "frames": recording.frames[rows].tolist(),
             "reference_frames": recording.frames[reference].tolist()} for recording, rows in sources]
    reference_force = None
    if config.force_scaled_sparsity:  # the contact frames' median force, the size the lambda was fitted at
        reference_force = float(np.median(np.linalg.norm(truth[contact_frames(measured, config)], axis=1)))
        if not reference_force > 0:
            raise ValueError(f"frames: the contact frames' median true |F| is {reference_force:g} N; force-scaled "
                             "sparsity needs frames pressed with a force the F/T sensor reads")
    return Calibration(sensor=description.name, stiffness=float(stiffness), poisson=float(poisson),
                       sparsity=float(scale / stiffness), mount=fitted if mount.calibrate else mount,
                       mount_fitted=mount.calibrate, config=config, front_end=front_end.to_dict(), data=data,
                       report=report, command=command or "calibration.bubble.calibrate (Python call)",
                       membrane=membrane, reference_force_n=reference_force,
                       rest_height_ratio=rest_height_ratio if config.rest_height_ratios != (1.0,) else None)

"""`BubbleSensor`: colour, depth and air pressure of a soft bubble in, a `TactileReading` out.

Pipeline per frame: dense flow of the printed pattern against the reference image
(`tactile.bubble.flow`), lifting of every mesh vertex to a 3D displacement with the current
depth (`tactile.bubble.lifting`), zero-force fill of unobserved vertices, then the membrane
FEM's estimate (`fem.BubbleModel.estimate`) with the calibrated stiffness, Poisson ratio and
sparsity, warm-started from the previous frame.

Force-scaled sparsity (``reference_force_n``, which ``tars calibrate --force-scaled-sparsity``
records): the group-sparse estimate shrinks every contact by about the same force, set by lambda
and the membrane's stiffness, so a light press loses a larger share of itself than a heavy one.
With a reference force, each frame's lambda is the calibrated one times ``|F_prev| /
reference_force_n`` (clipped to [`SPARSITY_SHARE_FLOOR`, 1]; `force_scaled_sparsity`), ``F_prev``
the previous valid frame's net force: below the reference the shrinkage stays the same share of
the force, at and above it nothing changes. The first frame of a stream, and the first after
`BubbleSensor.reset`, take the full lambda.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from fem import BubbleModel, Estimate
from fem.debias import REFITS
from fem.sparse_solver import SOLVE_METHODS
from tactile import fields
from tactile.bubble.description import SensorDescription, SensorDescriptionError
from tactile.bubble.flow import DenseFlow, FlowConfig
from tactile.bubble.lifting import LiftConfig, Observation, VertexTracker, ZeroForceFill, window_depth
from tactile.bubble.mesh_fit import DomeFit, fit_equilibrium_mesh, fit_reference_mesh, median_depth, reference_surface
from tactile.bubble.recording import Recording
from tactile.reading import ReadingQuality, TactileReading

DEPTH_COUNTS = 65535  # the largest value of a 16-bit depth image
# Force-scaled sparsity: lambda never below this share of the calibrated one (the light frames' noise
# stays bounded; chosen on the held-out simulated presses, README).
SPARSITY_SHARE_FLOOR = 0.25
MIN_PATTERN_CONTRAST = 1.0  # grey levels: the reference shows the printed pattern where its local contrast exceeds this


def force_scaled_sparsity(sparsity: float, reference_force_n: float | None, previous: Estimate | None) -> float:
    """m^2/N: lambda of the frame after ``previous`` (an `Estimate`; None: a stream's first frame),
    the calibrated ``sparsity`` times ``|F_prev| / reference_force_n`` clipped to
    [`SPARSITY_SHARE_FLOOR`, 1] (module docstring); ``sparsity`` itself when either is None."""
    if reference_force_n is None or previous is None:
        return sparsity
    share = float(np.linalg.norm(previous.net_force)) / reference_force_n
    return sparsity * min(max(share, SPARSITY_SHARE_FLOOR), 1.0)


def equilibrium_reference(description: SensorDescription, reference_depth: np.ndarray, ray_x, ray_y,
                          pressure_pa: float, lift: LiftConfig):
    """The equilibrium reference mesh of ``lift.equilibrium_reference`` (`mesh_fit.fit_equilibrium_mesh`):
    ``(vertices (M, 3) m, triangles, rim, the dome fit, the stress-free dome (M, 3) m, gauge Pa)``,
    the gauge ``pressure_pa`` (the reference's absolute pressure) less ``lift.ambient_pressure_pa``."""
    if not lift.rest_stiffness_n_per_m > 0:
        raise ValueError("lift.rest_stiffness_n_per_m: expected the E*t of the reference's inflation (> 0 N/m) with "
                         "lift.equilibrium_reference; tars calibrate chooses and records it")
    points, fit = reference_surface(description, reference_depth, ray_x, ray_y)
    gauge = lift.reference_gauge_pa(pressure_pa)
    vertices, rest, triangles, rim, _ = fit_equilibrium_mesh(description, points, fit, gauge,
                                                             lift.rest_stiffness_n_per_m, lift.rest_poisson)
    return vertices, triangles, rim, fit, rest, gauge


class InvalidFrameError(ValueError):
    """`BubbleSensor.estimate` of a frame the front end judged unreadable (see `BubbleSensor.process`)."""


@dataclass(frozen=True)
class QualityConfig:
    """Thresholds of the front end's verdicts on each frame and on the reference (saved with every
    calibration).

    Attributes:
        min_seen_fraction: a frame is invalid when the front end measured fewer than this share
            of the membrane vertices the camera sees in the reference (valid depth, the printed
            pattern visible, tracked by the flow, not an outlier); clean frames of the shipped
            presses measure 99-100%.
        texture_ratio: a vertex shows the printed pattern when the local contrast at its tracked
            pixel exceeds this share of the reference's at its reference pixel (a black or
            saturated image shows none).
        min_reference_visible: the reference frames must show at least this share of the
            described membrane's non-rim vertices (the mesh fit holding there, the pattern
            visible); less means the description (depth unit, camera transform, rim) does not
            fit the recording. The shipped presses show 90-96%.
        reference_dent_m: m. The reference shows a press when, against some other frame of the
            recording, at least three vertices lie more than this nearer the camera in the
            reference (beyond the median change over the membrane) ...
        reference_dent_ratio: ... and this many times more than the deepest press of that frame
            against the reference (which a free reference sees in a pressed frame).
        reference_check_frames: other frames, evenly spread, that the reference is compared with.
    """

    min_seen_fraction: float = 0.7
    texture_ratio: float = 0.1
    min_reference_visible: float = 0.5
    reference_dent_m: float = 1.0e-3
    reference_dent_ratio: float = 1.5
    reference_check_frames: int = 12

    def __post_init__(self):
        for name in ("min_seen_fraction", "texture_ratio", "min_reference_visible"):
            fields.number("quality config", name, getattr(self, name), 0.0, 1.0)
        fields.number("quality config", "reference_dent_m", self.reference_dent_m, 0.0, 0.1, "m", low_open=True)
        fields.number("quality config", "reference_dent_ratio", self.reference_dent_ratio, 1.0, 100.0)
        # stored as an int: a file's 12.0 is a count, which np.linspace would refuse later
        object.__setattr__(self, "reference_check_frames", fields.number(
            "quality config", "reference_check_frames", self.reference_check_frames, 0, 1000, integer=True))


@dataclass(frozen=True)
class FrontEndConfig:
    """Settings of the front end (saved with every calibration).

    Attributes:
        flow: the optical flow's settings.
        lift: the lifting's settings.
        contact_threshold_pa: Pa, normal pressure above which a vertex is in contact.
        quality: the thresholds of the frame and reference verdicts.
        solve_method: how each frame's group-sparse estimate is solved, one of
            ``fem.sparse_solver.SOLVE_METHODS`` (`fem.BubbleModel.estimate`'s ``method``): "admm"
            (the default), "auto", or "active-set", which first tries an active-set Newton on the
            forces when the previous frame's contact held few vertices. Every method stops at the same
            certified duality gap, so the choice moves the forces only within the solver's
            tolerance; it is a matter of speed, which depends on the calibration's sparsity
            (README, "Soft bubble: speed").
        refit: how each frame's group-sparse estimate is finished: None (its own forces) or one
            of ``fem.debias.REFITS`` (`fem.BubbleModel.estimate`'s ``debias``: the shrinkage
            removed by a low-rank refit). Unlike the solve method it moves the forces, so a
            calibration fits its parameters with the refit it records (``tars calibrate
            --refit``).
    """

    flow: FlowConfig = field(default_factory=FlowConfig)
    lift: LiftConfig = field(default_factory=LiftConfig)
    contact_threshold_pa: float = 2000.0
    quality: QualityConfig = field(default_factory=QualityConfig)
    solve_method: str = "admm"
    refit: str | None = None

    def __post_init__(self):
        for name, kind in (("flow", FlowConfig), ("lift", LiftConfig), ("quality", QualityConfig)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name}: expected a {kind.__name__}, got {type(getattr(self, name)).__name__}")
        threshold = self.contact_threshold_pa
        if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) or not (
                np.isfinite(threshold) and threshold >= 0):
            raise ValueError(f"contact_threshold_pa: expected a finite pressure >= 0 Pa, got {threshold!r}")
        if self.solve_method not in SOLVE_METHODS:
            raise ValueError(f"solve_method: expected one of {SOLVE_METHODS}, got {self.solve_method!r}")
        if self.refit is not None and self.refit not in REFITS:
            raise ValueError(f"refit: expected null or one of {REFITS}, got {self.refit!r}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>", name: str = "front_end") -> "FrontEndConfig":
        """Validate a saved front-end section; raises ``ValueError`` naming ``source`` and the field
        (unknown fields included: a misspelt setting is not silently replaced by its default)."""
        data = fields.mapping(source, name, data)
        fields.known_keys(source, name, data, ("flow", "lift", "contact_threshold_pa", "quality", "solve_method",
                                               "refit"))
        parts = {}
        for key, kind in (("flow", FlowConfig), ("lift", LiftConfig), ("quality", QualityConfig)):
            values = dict(fields.mapping(source, f"{name}.{key}", data.get(key, {})))
            fields.known_keys(source, f"{name}.{key}", values, [f.name for f in dataclasses.fields(kind)])
            values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
            try:
                parts[key] = kind(**values)
            except (TypeError, ValueError) as error:
                raise fields.FieldError(f"{source}: {name}.{key}: {error}") from error
        if "contact_threshold_pa" in data:
            parts["contact_threshold_pa"] = fields.number(source, f"{name}.contact_threshold_pa",
                                                          data["contact_threshold_pa"], 0.0, 1e6, "Pa")
        for key in ("solve_method", "refit"):
            if key in data:
                parts[key] = data[key]
        try:
            return cls(**parts)
        except ValueError as error:  # the solve method's and the refit's checks (every other field is checked above)
            raise fields.FieldError(f"{source}: {name}.{error}") from error


@dataclass(frozen=True)
class BubbleFrame:
    """One frame through the front end.

    Attributes:
        quality: the verdict on what the front end saw (`tactile.ReadingQuality`).
        estimate: the FEM estimate, or None when the frame is invalid (it was not solved).
        observation: the raw displacements (`Observation`).
    """

    quality: ReadingQuality
    estimate: Estimate | None
    observation: Observation

    @property
    def valid(self) -> bool:
        return self.quality.valid


def check_color(color, shape: tuple[int, int], name: str = "color") -> np.ndarray:
    """Validate an (H, W, 3) uint8 image of the expected (H, W)."""
    color = np.asarray(color)
    if color.dtype != np.uint8 or color.shape != (*shape, 3):
        raise ValueError(f"{name}: expected a {shape[1]}x{shape[0]} 3-channel uint8 image, "
                         f"got {color.dtype} of shape {color.shape}")
    return color


def check_depth(depth, shape: tuple[int, int], name: str = "depth", unit_m: float | None = None) -> np.ndarray:
    """Validate an (H, W) float depth in m (0 = no depth; NaN is rejected).

    Integer images (raw depth counts) are refused; with ``unit_m`` (m per count of the sensor's
    16-bit depth images) so is any depth beyond the ``65535 * unit_m`` m a count can give (counts
    or millimetres passed where metres are wanted)."""
    raw = np.asarray(depth)
    if raw.dtype.kind in "iub":
        raise ValueError(f"{name}: expected float depth in m, got a {raw.dtype} image (raw depth counts? multiply "
                         "them by the sensor description's camera.depth_unit_m)")
    try:
        depth = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name}: expected a numeric depth image in m, got {raw.dtype}") from error
    if depth.shape != shape:
        raise ValueError(f"{name}: expected a {shape[1]}x{shape[0]} depth image, got shape {depth.shape}")
    if not depth.size:
        return depth
    low, high = depth.min(), depth.max()  # NaN and inf show in these: two reductions, no temporary masks
    if not (np.isfinite(low) and np.isfinite(high)):
        raise ValueError(f"{name}: contains NaN or inf; mark missing depth with 0 m")
    if low < 0:
        raise ValueError(f"{name}: negative depth values (expected m, 0 = no depth)")
    if unit_m is not None and high > DEPTH_COUNTS * unit_m * (1 + 1e-9):
        raise ValueError(f"{name}: depth up to {high:.6g} m, beyond the {DEPTH_COUNTS * unit_m:.6g} m that "
                         f"16-bit depth counts of {unit_m:g} m can give; counts or millimetres passed as metres?")
    return depth


class BubbleSensor:
    """The soft-bubble front end with its membrane model.

    Build it with `BubbleSensor.from_reference` or `BubbleSensor.from_recording`.

    Attributes:
        description: the `SensorDescription`.
        model: the `fem.BubbleModel` on the fitted reference mesh (stiffness, poisson, membrane).
        sparsity: m^2/N, lambda of the group-sparse estimate (0 = direct).
        reference_force_n: N, the force at and above which the full ``sparsity`` applies (force-scaled
            sparsity, see the module docstring), or None: the same lambda on every frame.
        reference_pressure_pa: Pa, absolute air pressure of the reference frames.
        mesh_fit: the `DomeFit` of the reference mesh.
        config: the `FrontEndConfig`.
    """

    def __init__(self, description: SensorDescription, model: BubbleModel, tracker: VertexTracker,
                 reference_color: np.ndarray, reference_pressure_pa: float, sparsity: float,
                 mesh_fit: DomeFit, config: FrontEndConfig, reference_force_n: float | None = None):
        if not np.isfinite(sparsity) or sparsity < 0:
            raise ValueError(f"sparsity: expected lambda >= 0 m^2/N, got {sparsity!r}")
        if reference_force_n is not None and not (np.isfinite(reference_force_n) and reference_force_n > 0):
            raise ValueError(f"reference_force_n: expected a force > 0 N or None, got {reference_force_n!r}")
        self.reference_force_n = None if reference_force_n is None else float(reference_force_n)
        self.description = description
        self.model = model
        self.tracker = tracker
        self.reference_color = reference_color
        self.reference_pressure_pa = float(reference_pressure_pa)
        self.sparsity = float(sparsity)
        self.mesh_fit = mesh_fit
        self.config = config
        self.flow = DenseFlow(reference_color, config.flow)
        # K also for the nonlinear membrane: its tangent at the (unstressed) reference, and the
        # hidden vertices carry only small displacements.
        self.fill = ZeroForceFill(model.K, model.rim)
        self.last_estimate: Estimate | None = None
        # The printed pattern's local contrast at each vertex's reference pixel: a frame shows the
        # pattern at a vertex when its own contrast there is a share of this.
        self.reference_contrast = self.flow.contrast_at(self.flow.contrast(self.flow.reference_gray),
                                                        tracker.pixels)  # (M,)

    @classmethod
    def from_reference(cls, description: SensorDescription, colors, depths, pressures_pa, ray_x, ray_y,
                       stiffness: float = 800.0, poisson: float = 0.5, sparsity: float = 0.0,
                       config: FrontEndConfig = FrontEndConfig(), reference: str = "the reference frames",
                       membrane: str = "linear", reference_force_n: float | None = None,
                       rest_height_ratio: float | None = None) -> "BubbleSensor":
        """Fit the reference mesh to contact-free frames and build the sensor.

        Args:
            description: the sensor description.
            colors: K images (H, W, 3) uint8 BGR, no contact (the first is the flow reference).
            depths: K depths (H, W) float64, m (0 = no depth).
            pressures_pa: K absolute air pressures, Pa.
            ray_x, ray_y: (H, W) camera rays of the recording.
            stiffness: E * t, N/m. poisson: in [0, 0.5]. sparsity: m^2/N.
            config: the front end's settings.
            reference: what the reference frames are, for messages (e.g. "frames [0] of rec").
            membrane: the membrane model, "linear" or "nonlinear" (`fem.BubbleModel`).
            rest_height_ratio: the nonlinear model's rest shape, the reference dome lowered to
                this share of its height (`fem.BubbleModel`); None: the reference unstressed. With
                ``config.lift.equilibrium_reference`` the mesh is the inflation of a fitted stress-free
                dome instead (`equilibrium_reference`), and a nonlinear model is pre-stressed from it.
            reference_force_n: N, force-scaled sparsity's reference force (module docstring), or None.

        Raises:
            SensorDescriptionError: when the reference frames show less than
                ``config.quality.min_reference_visible`` of the described membrane (the depth
                unit, camera transform or rim does not fit), or no printed pattern.
        """
        shape = (description.height, description.width)
        colors = [check_color(c, shape, f"colors[{k}]") for k, c in enumerate(colors)]
        depths = [check_depth(d, shape, f"depths[{k}]", description.depth_unit_m) for k, d in enumerate(depths)]
        pressures = description.check_pressure_pa(pressures_pa, source="pressures_pa")
        if not colors or len(colors) != len(depths) or len(colors) != len(pressures):
            raise ValueError(f"colors, depths, pressures_pa: expected as many (>= 1) of each, got "
                             f"{len(colors)}, {len(depths)}, {len(pressures)}")
        if np.shape(ray_x) != shape or np.shape(ray_y) != shape:
            raise ValueError(f"ray_x, ray_y: expected shape {shape}, got {np.shape(ray_x)} and {np.shape(ray_y)}")
        reference_depth = median_depth(depths)
        rest_shape = {"rest_height_ratio": rest_height_ratio}
        if config.lift.equilibrium_reference:
            if rest_height_ratio is not None:
                raise ValueError(f"rest_height_ratio: expected None with lift.equilibrium_reference (its rest shape "
                                 f"is the fitted stress-free dome), got {rest_height_ratio}")
            vertices, triangles, rim, fit, rest, gauge = equilibrium_reference(
                description, reference_depth, ray_x, ray_y, float(np.mean(pressures)), config.lift)
            rest_shape = {"rest_vertices": rest, "reference_gauge": gauge} if membrane == "nonlinear" else {}
        else:
            vertices, triangles, rim, fit = fit_reference_mesh(description, reference_depth, ray_x, ray_y)
        model = BubbleModel(vertices, triangles, rim, stiffness=stiffness, poisson=poisson,
                            contact_threshold=config.contact_threshold_pa, membrane=membrane, **rest_shape)
        tracker = VertexTracker(vertices, triangles, rim, reference_depth, ray_x, ray_y, description.pinhole,
                                description.mesh_from_camera, config.lift)
        sensor = cls(description, model, tracker, colors[0], float(np.mean(pressures)), sparsity, fit, config,
                     reference_force_n)
        sensor._check_reference_view(reference)
        return sensor

    def _check_reference_view(self, reference: str) -> None:
        """Refuse a reference in which the camera sees too little of the described membrane."""
        interior = max(int(self.model.interior.sum()), 1)
        seen = float(self.tracker.visible.sum()) / interior
        need = self.config.quality.min_reference_visible
        source, unit = self.description.source, self.description.depth_unit_m
        if seen < need:
            raise SensorDescriptionError(
                f"{source}: in {reference} the camera sees only {seen:.0%} of the described membrane (at least "
                f"{need:.0%} expected: depth within {1e3 * self.config.lift.visible_tolerance_m:g} mm of the fitted "
                f"dome); does camera.depth_unit_m ({unit:g} m), camera.camera_from_mesh or the rim fit this recording?")
        patterned = float(np.sum(self.reference_contrast[self.tracker.visible] > MIN_PATTERN_CONTRAST)) / interior
        if patterned < need:
            raise SensorDescriptionError(
                f"{source}: the colour image of {reference} shows the printed pattern at only {patterned:.0%} of the "
                f"membrane (at least {need:.0%} expected); a dark, saturated or covered reference image?")

    def check_reference(self, recording: Recording, rows, depth_unit_m: float | None = None) -> None:
        """Refuse reference rows of ``recording`` that already show a press.

        A free membrane is at its farthest from the camera where nothing presses; a press in the
        reference shows as vertices nearer the camera in the reference than in the recording's
        free frames, by much more than any press of those frames against the reference (see
        `QualityConfig`). Up to ``reference_check_frames`` other frames, evenly spread, are compared.

        Raises:
            ValueError: naming the reference frame(s), the frame that shows them pressed and the depth.
        """
        quality = self.config.quality
        rows = sorted(int(r) for r in rows)
        chosen = set(rows)
        others = [k for k in range(recording.n_frames) if k not in chosen]
        if not others or quality.reference_check_frames == 0:
            return
        picks = np.unique(np.linspace(0, len(others) - 1, min(quality.reference_check_frames, len(others)))
                          .round().astype(int))
        unit = self.description.depth_unit_m if depth_unit_m is None else depth_unit_m
        tracker, visible = self.tracker, self.tracker.visible
        worst = None
        for pick in picks:
            row = others[int(pick)]
            z = window_depth(recording.depth(recording.frames[row], unit), tracker.pixels, tracker.config)
            change = (z - tracker.reference_z)[visible]
            change = change[np.isfinite(change)]
            if len(change) < 10:
                continue  # a dropout: nothing to compare
            change = np.sort(change - np.median(change))
            farther, nearer = change[-3], -change[2]  # m: the reference nearer / farther than this frame
            if farther > quality.reference_dent_m and farther > quality.reference_dent_ratio * max(
                    nearer, 0.3 * quality.reference_dent_m):
                if worst is None or farther > worst[0]:
                    worst = (farther, row)
        if worst is not None:
            frames = [int(recording.frames[r]) for r in rows]
            depth, row = worst
            raise ValueError(
                f"reference_frames: reference frame(s) {frames} (rows {rows}) of {recording.directory} already show a "
                f"press: the membrane there lies up to {1e3 * depth:.1f} mm nearer the camera than in frame "
                f"{int(recording.frames[row])} (row {row}); choose contact-free reference frames")

    @classmethod
    def from_recording(cls, recording: Recording, description: SensorDescription, reference_frames=(0,),
                       **parameters) -> "BubbleSensor":
        """`from_reference` on frames of a recording (rows of frames.csv, e.g. ``(0, 1, 2)``).

        Keyword parameters as `from_reference` (stiffness, poisson, sparsity, config, membrane,
        rest_height_ratio, reference_force_n).
        """
        recording.check_fits(description)
        rows = [int(k) for k in reference_frames]
        if not rows or min(rows) < 0 or max(rows) >= recording.n_frames:
            raise ValueError(f"reference_frames: expected rows in [0, {recording.n_frames}), got {rows}")
        frames = recording.frames[rows]
        pressures = description.pressure_pa(recording.column(description.pressure_column)[rows])
        sensor = cls.from_reference(description, [recording.color(f) for f in frames],
                                    [recording.depth(f, description.depth_unit_m) for f in frames],
                                    pressures, recording.ray_x, recording.ray_y,
                                    reference=f"reference frame(s) {frames.tolist()} of {recording.directory}",
                                    **parameters)
        sensor.check_reference(recording, rows)
        return sensor

    def with_parameters(self, stiffness: float | None = None, poisson: float | None = None,
                        sparsity: float | None = None) -> "BubbleSensor":
        """A sensor on the same reference with other membrane parameters (no warm-start state; the
        force-scaled sparsity's ``reference_force_n`` kept)."""
        model = self.model
        if stiffness is not None or poisson is not None:
            model = model.with_parameters(stiffness=stiffness, poisson=poisson)
        return BubbleSensor(self.description, model, self.tracker, self.reference_color,
                            self.reference_pressure_pa, self.sparsity if sparsity is None else sparsity,
                            self.mesh_fit, self.config, self.reference_force_n)

    def sparsity_after(self, previous: Estimate | None) -> float:
        """m^2/N: lambda of the frame that follows ``previous`` (None: the first of a stream), the
        calibrated ``sparsity`` scaled to ``previous``'s net force when ``reference_force_n`` is set
        (`force_scaled_sparsity`)."""
        return force_scaled_sparsity(self.sparsity, self.reference_force_n, previous)

    def reset(self) -> None:
        """Forget the previous frame (flow and solver warm starts, and the force that scales the next
        frame's lambda, which is then the full one), e.g. before a new recording."""
        self.flow.reset()
        self.last_estimate = None

    @property
    def image_shape(self) -> tuple[int, int]:
        return (self.description.height, self.description.width)

    def pixel_flow(self, color) -> np.ndarray:
        """(M, 2) px: the dense flow of ``color`` against the reference, at each vertex's pixel."""
        color = check_color(color, self.image_shape)
        return self.flow.sample(self.flow(color), self.tracker.pixels)

    def observe(self, color, depth) -> Observation:
        """Raw displacements of the visible vertices (flow + lifting), mesh frame, m, with the
        verdict on the frame (``observation.quality``, a `tactile.ReadingQuality`).

        A frame whose colour image shows the printed pattern at too little of the membrane (dark,
        saturated, covered) is not tracked at all; one that turns out invalid for its image or its
        tracking leaves the flow's warm start as it was (one invalid for its depth alone keeps the
        flow of its good image), so no invalid frame leaves a wrong trace in the stream."""
        color = check_color(color, self.image_shape)
        depth = check_depth(depth, self.image_shape, unit_m=self.description.depth_unit_m)
        gray = self.flow.gray(color)
        quality, tracker = self.config.quality, self.tracker
        contrast = self.flow.contrast(gray)  # one map, sampled at the reference and the tracked pixels
        pattern = self._pattern_seen(contrast, tracker.pixels)
        if self._share(pattern) < quality.min_seen_fraction:
            depth_valid = tracker.visible & np.isfinite(window_depth(depth, tracker.pixels, tracker.config))
            nothing = np.zeros(self.model.n_vertices, dtype=bool)
            observation = Observation(np.zeros((self.model.n_vertices, 3)), nothing, depth_valid)
            return dataclasses.replace(observation, quality=self._verdict(observation, pattern))
        warm = self.flow.warm_state()
        pixel_flow = self.flow.sample(self.flow.flow_of_gray(gray), tracker.pixels)
        observation = tracker.observe(pixel_flow, depth)
        pattern = self._pattern_seen(contrast, tracker.pixels + pixel_flow)
        verdict = self._verdict(observation, pattern)
        measures = dict(verdict.measures)
        if not verdict.valid and (measures["pattern"] < quality.min_seen_fraction
                                  or measures["depth"] >= quality.min_seen_fraction):
            # The flow itself is in doubt (the image, or the tracking, failed): the next frame starts
            # from the last good flow. A frame invalid for its depth alone keeps its flow, which
            # came from a good image.
            self.flow.restore(warm)
        return dataclasses.replace(observation, quality=verdict)

    def _pattern_seen(self, contrast: np.ndarray, pixels: np.ndarray) -> np.ndarray:
        """(M,) bool: the vertices whose pixels (M, 2) show the printed pattern in a frame whose
        `DenseFlow.contrast` map is ``contrast`` (see `QualityConfig.texture_ratio`)."""
        return self.flow.contrast_at(contrast, pixels) > self.config.quality.texture_ratio * self.reference_contrast

    def _share(self, mask: np.ndarray) -> float:
        """The share of the reference-visible vertices in ``mask``."""
        return float(np.sum(mask & self.tracker.visible)) / max(int(self.tracker.visible.sum()), 1)

    def _verdict(self, observation: Observation, pattern: np.ndarray) -> ReadingQuality:
        """The `ReadingQuality` of a frame: the share of the reference-visible vertices measured
        (valid depth, the pattern seen, tracked, not an outlier) against ``min_seen_fraction``."""
        quality = self.config.quality
        depth = self._share(observation.depth_valid) if observation.depth_valid is not None else 1.0
        seen_pattern = self._share(pattern)
        seen = self._share(observation.observed & pattern)
        need = quality.min_seen_fraction
        reason = ""
        if seen < need:
            if depth < need and depth <= seen_pattern:
                near, far = self.config.lift.depth_range_m
                reason = (f"valid depth at only {depth:.0%} of the membrane (a depth dropout, or depth outside "
                          f"{near:g}-{far:g} m)")
            elif seen_pattern < need:
                reason = (f"the printed pattern is seen at only {seen_pattern:.0%} of the membrane (a dark, saturated "
                          "or covered colour image)")
            else:
                reason = (f"only {seen:.0%} of the membrane tracked (flow lost, or displacements beyond the outlier "
                          "bounds)")
        return ReadingQuality(seen >= need, seen, need, reason,
                              (("depth", depth), ("pattern", seen_pattern), ("tracked", seen)))

    def displacements(self, observation: Observation, delta_p: float = 0.0) -> np.ndarray:
        """(M, 3) m: an observation with unobserved vertices filled (no contact force under the
        pressure change ``delta_p``, Pa) and the rim fixed."""
        return self.fill(observation, self.model.pressure_load(delta_p))

    def delta_p(self, pressure_pa: float) -> float:
        """Pa: the pressure change from the reference, after checking the absolute pressure's range."""
        pressure = self.description.check_pressure_pa([pressure_pa], "pressure_pa")
        return float(pressure[0] - self.reference_pressure_pa)

    def process(self, color, depth, pressure_pa: float) -> BubbleFrame:
        """One frame: the verdict on what the front end saw and, for a valid frame, the FEM
        estimate warm-started from the previous valid one.

        An invalid frame (see `QualityConfig`) is not solved and leaves the warm starts as they
        were: the frames after it are estimated as if it had not been there.

        Args:
            color: (H, W, 3) uint8 BGR. depth: (H, W) float64 m (0 = none). pressure_pa: Pa absolute.
        """
        delta_p = self.delta_p(pressure_pa)
        observation = self.observe(color, depth)
        if not observation.quality.valid:
            return BubbleFrame(observation.quality, None, observation)
        displacements = self.displacements(observation, delta_p)
        initial = self.last_estimate if self.last_estimate is not None and self.last_estimate.model is self.model else None
        estimate = self.model.estimate(displacements, delta_p, sparsity=self.sparsity_after(initial),
                                       initial=initial, method=self.config.solve_method,
                                       debias=self.config.refit)
        self.last_estimate = estimate
        return BubbleFrame(observation.quality, estimate, observation)

    def estimate(self, color, depth, pressure_pa: float) -> Estimate:
        """The FEM estimate of one frame (`process`), warm-started from the previous valid one.

        Raises:
            InvalidFrameError: when the front end judged the frame unreadable (with the reason);
                `process` and `read` return the verdict instead.
        """
        frame = self.process(color, depth, pressure_pa)
        if frame.estimate is None:
            raise InvalidFrameError(f"frame: invalid, {frame.quality.reason}")
        return frame.estimate

    def read(self, color, depth, pressure_pa: float, timestamp: float = 0.0) -> TactileReading:
        """A `TactileReading` of one frame: contact vertices (deformed positions, mesh frame, m),
        the net wrench on the membrane and the normal pressure at those vertices (Pa), with the
        frame's `ReadingQuality`. An invalid frame gives an invalid reading: NaN wrench, no points."""
        frame = self.process(color, depth, pressure_pa)
        if frame.estimate is None:
            return TactileReading.invalid("bubble", frame.quality, timestamp=timestamp)
        return reading_from_estimate(frame.estimate, timestamp, frame.quality)


def reading_from_estimate(estimate: Estimate, timestamp: float = 0.0, quality: ReadingQuality | None = None
                          ) -> TactileReading:
    """The `TactileReading` of a bubble estimate (see `BubbleSensor.read`)."""
    mask = estimate.contact_mask
    points = estimate.model.vertices[mask] + estimate.displacements[mask]
    return TactileReading(sensor="bubble", points=points, wrench=estimate.wrench,
                          pressure=estimate.normal_pressure[mask], timestamp=timestamp, quality=quality)

"""`BubbleSensor`: colour, depth and air pressure of a soft bubble in, a `TactileReading` out.

Pipeline per frame: dense flow of the printed pattern against the reference image
(`tactile.bubble.flow`), lifting of every mesh vertex to a 3D displacement with the current
depth (`tactile.bubble.lifting`), zero-force fill of unobserved vertices, then the membrane
FEM's estimate (`fem.BubbleModel.estimate`) with the calibrated stiffness, Poisson ratio and
sparsity, warm-started from the previous frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fem import BubbleModel, Estimate
from tactile.bubble.description import SensorDescription
from tactile.bubble.flow import DenseFlow, FlowConfig
from tactile.bubble.lifting import LiftConfig, Observation, VertexTracker, ZeroForceFill
from tactile.bubble.mesh_fit import DomeFit, fit_reference_mesh, median_depth
from tactile.bubble.recording import Recording
from tactile.reading import TactileReading


@dataclass(frozen=True)
class FrontEndConfig:
    """Settings of the front end (saved with every calibration).

    Attributes:
        flow: the optical flow's settings.
        lift: the lifting's settings.
        contact_threshold_pa: Pa, normal pressure above which a vertex is in contact.
    """

    flow: FlowConfig = field(default_factory=FlowConfig)
    lift: LiftConfig = field(default_factory=LiftConfig)
    contact_threshold_pa: float = 2000.0

    def __post_init__(self):
        if not isinstance(self.flow, FlowConfig):
            raise ValueError(f"flow: expected a FlowConfig, got {type(self.flow).__name__}")
        if not isinstance(self.lift, LiftConfig):
            raise ValueError(f"lift: expected a LiftConfig, got {type(self.lift).__name__}")
        threshold = self.contact_threshold_pa
        if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) or not (
                np.isfinite(threshold) and threshold >= 0):
            raise ValueError(f"contact_threshold_pa: expected a finite pressure >= 0 Pa, got {threshold!r}")

    def to_dict(self) -> dict:
        from dataclasses import asdict

        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "FrontEndConfig":
        lift = dict(data.get("lift", {}))
        if "depth_range_m" in lift:
            lift["depth_range_m"] = tuple(lift["depth_range_m"])
        given = {"contact_threshold_pa": float(data["contact_threshold_pa"])} if "contact_threshold_pa" in data else {}
        return cls(flow=FlowConfig(**data.get("flow", {})), lift=LiftConfig(**lift), **given)


def check_color(color, shape: tuple[int, int], name: str = "color") -> np.ndarray:
    """Validate an (H, W, 3) uint8 image of the expected (H, W)."""
    color = np.asarray(color)
    if color.dtype != np.uint8 or color.shape != (*shape, 3):
        raise ValueError(f"{name}: expected a {shape[1]}x{shape[0]} 3-channel uint8 image, "
                         f"got {color.dtype} of shape {color.shape}")
    return color


def check_depth(depth, shape: tuple[int, int], name: str = "depth") -> np.ndarray:
    """Validate an (H, W) float depth in m (0 = no depth; NaN is rejected)."""
    depth = np.asarray(depth, dtype=np.float64)
    if depth.shape != shape:
        raise ValueError(f"{name}: expected a {shape[1]}x{shape[0]} depth image, got shape {depth.shape}")
    if not np.all(np.isfinite(depth)):
        raise ValueError(f"{name}: contains NaN or inf; mark missing depth with 0 m")
    if np.any(depth < 0):
        raise ValueError(f"{name}: negative depth values (expected m, 0 = no depth)")
    return depth


class BubbleSensor:
    """The soft-bubble front end with its membrane model.

    Build it with `BubbleSensor.from_reference` or `BubbleSensor.from_recording`.

    Attributes:
        description: the `SensorDescription`.
        model: the `fem.BubbleModel` on the fitted reference mesh (stiffness, poisson).
        sparsity: m^2/N, lambda of the group-sparse estimate (0 = direct).
        reference_pressure_pa: Pa, absolute air pressure of the reference frames.
        mesh_fit: the `DomeFit` of the reference mesh.
        config: the `FrontEndConfig`.
    """

    def __init__(self, description: SensorDescription, model: BubbleModel, tracker: VertexTracker,
                 reference_color: np.ndarray, reference_pressure_pa: float, sparsity: float,
                 mesh_fit: DomeFit, config: FrontEndConfig):
        if not np.isfinite(sparsity) or sparsity < 0:
            raise ValueError(f"sparsity: expected lambda >= 0 m^2/N, got {sparsity!r}")
        self.description = description
        self.model = model
        self.tracker = tracker
        self.reference_color = reference_color
        self.reference_pressure_pa = float(reference_pressure_pa)
        self.sparsity = float(sparsity)
        self.mesh_fit = mesh_fit
        self.config = config
        self.flow = DenseFlow(reference_color, config.flow)
        self.fill = ZeroForceFill(model.K, model.rim)
        self.last_estimate: Estimate | None = None

    @classmethod
    def from_reference(cls, description: SensorDescription, colors, depths, pressures_pa, ray_x, ray_y,
                       stiffness: float = 800.0, poisson: float = 0.5, sparsity: float = 0.0,
                       config: FrontEndConfig = FrontEndConfig()) -> "BubbleSensor":
        """Fit the reference mesh to contact-free frames and build the sensor.

        Args:
            description: the sensor description.
            colors: K images (H, W, 3) uint8 BGR, no contact (the first is the flow reference).
            depths: K depths (H, W) float64, m (0 = no depth).
            pressures_pa: K absolute air pressures, Pa.
            ray_x, ray_y: (H, W) camera rays of the recording.
            stiffness: E * t, N/m. poisson: in [0, 0.5]. sparsity: m^2/N.
            config: the front end's settings.
        """
        shape = (description.height, description.width)
        colors = [check_color(c, shape, f"colors[{k}]") for k, c in enumerate(colors)]
        depths = [check_depth(d, shape, f"depths[{k}]") for k, d in enumerate(depths)]
        pressures = description.check_pressure_pa(pressures_pa, source="pressures_pa")
        if not colors or len(colors) != len(depths) or len(colors) != len(pressures):
            raise ValueError(f"colors, depths, pressures_pa: expected as many (>= 1) of each, got "
                             f"{len(colors)}, {len(depths)}, {len(pressures)}")
        if np.shape(ray_x) != shape or np.shape(ray_y) != shape:
            raise ValueError(f"ray_x, ray_y: expected shape {shape}, got {np.shape(ray_x)} and {np.shape(ray_y)}")
        reference_depth = median_depth(depths)
        vertices, triangles, rim, fit = fit_reference_mesh(description, reference_depth, ray_x, ray_y)
        model = BubbleModel(vertices, triangles, rim, stiffness=stiffness, poisson=poisson,
                            contact_threshold=config.contact_threshold_pa)
        tracker = VertexTracker(vertices, triangles, rim, reference_depth, ray_x, ray_y, description.pinhole,
                                description.mesh_from_camera, config.lift)
        return cls(description, model, tracker, colors[0], float(np.mean(pressures)), sparsity, fit, config)

    @classmethod
    def from_recording(cls, recording: Recording, description: SensorDescription, reference_frames=(0,),
                       **parameters) -> "BubbleSensor":
        """`from_reference` on frames of a recording (rows of frames.csv, e.g. ``(0, 1, 2)``).

        Keyword parameters as `from_reference` (stiffness, poisson, sparsity, config).
        """
        recording.check_fits(description)
        rows = [int(k) for k in reference_frames]
        if not rows or min(rows) < 0 or max(rows) >= recording.n_frames:
            raise ValueError(f"reference_frames: expected rows in [0, {recording.n_frames}), got {rows}")
        frames = recording.frames[rows]
        pressures = description.pressure_pa(recording.column(description.pressure_column)[rows])
        return cls.from_reference(description, [recording.color(f) for f in frames],
                                  [recording.depth(f, description.depth_unit_m) for f in frames],
                                  pressures, recording.ray_x, recording.ray_y, **parameters)

    def with_parameters(self, stiffness: float | None = None, poisson: float | None = None,
                        sparsity: float | None = None) -> "BubbleSensor":
        """A sensor on the same reference with other membrane parameters (no warm-start state)."""
        model = self.model
        if stiffness is not None or poisson is not None:
            model = model.with_parameters(stiffness=stiffness, poisson=poisson)
        return BubbleSensor(self.description, model, self.tracker, self.reference_color,
                            self.reference_pressure_pa, self.sparsity if sparsity is None else sparsity,
                            self.mesh_fit, self.config)

    def reset(self) -> None:
        """Forget the previous frame (flow and solver warm starts), e.g. before a new recording."""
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
        """Raw displacements of the visible vertices (flow + lifting), mesh frame, m."""
        pixel_flow = self.pixel_flow(color)
        return self.tracker.observe(pixel_flow, check_depth(depth, self.image_shape))

    def displacements(self, observation: Observation, delta_p: float = 0.0) -> np.ndarray:
        """(M, 3) m: an observation with unobserved vertices filled (no contact force under the
        pressure change ``delta_p``, Pa) and the rim fixed."""
        return self.fill(observation, self.model.pressure_load(delta_p))

    def delta_p(self, pressure_pa: float) -> float:
        """Pa: the pressure change from the reference, after checking the absolute pressure's range."""
        pressure = self.description.check_pressure_pa([pressure_pa], "pressure_pa")
        return float(pressure[0] - self.reference_pressure_pa)

    def estimate(self, color, depth, pressure_pa: float) -> Estimate:
        """The FEM estimate of one frame, warm-started from the previous one.

        Args:
            color: (H, W, 3) uint8 BGR. depth: (H, W) float64 m (0 = none). pressure_pa: Pa absolute.
        """
        delta_p = self.delta_p(pressure_pa)
        displacements = self.displacements(self.observe(color, depth), delta_p)
        initial = self.last_estimate if self.last_estimate is not None and self.last_estimate.model is self.model else None
        estimate = self.model.estimate(displacements, delta_p, sparsity=self.sparsity, initial=initial)
        self.last_estimate = estimate
        return estimate

    def read(self, color, depth, pressure_pa: float, timestamp: float = 0.0) -> TactileReading:
        """A `TactileReading` of one frame: contact vertices (deformed positions, mesh frame, m),
        the net wrench on the membrane and the normal pressure at those vertices (Pa)."""
        estimate = self.estimate(color, depth, pressure_pa)
        return reading_from_estimate(estimate, timestamp)


def reading_from_estimate(estimate: Estimate, timestamp: float = 0.0) -> TactileReading:
    """The `TactileReading` of a bubble estimate (see `BubbleSensor.read`)."""
    mask = estimate.contact_mask
    points = estimate.model.vertices[mask] + estimate.displacements[mask]
    return TactileReading(sensor="bubble", points=points, wrench=estimate.wrench,
                          pressure=estimate.normal_pressure[mask], timestamp=timestamp)

"""The one reading type that every tactile sensor path returns."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

KNOWN_SENSORS = ("bubble", "gelsight_mini")


def _frozen_array(name: str, value, shape: tuple, dtype=np.float64) -> np.ndarray:
    """Copy ``value`` to a read-only float array of ``shape`` (``-1`` = any length), or raise."""
    try:
        array = np.array(value, dtype=dtype, copy=True)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name}: expected a numeric array of shape {shape}, got {value!r}") from error
    if array.ndim != len(shape) or any(s != -1 and s != a for s, a in zip(shape, array.shape)):
        expected = "(" + ", ".join("N" if s == -1 else str(s) for s in shape) + ")"
        raise ValueError(f"{name}: expected shape {expected}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: contains NaN or inf")
    array.flags.writeable = False
    return array


@dataclass(frozen=True)
class ReadingQuality:
    """What a sensor's front end could see in one frame, and the verdict drawn from it.

    Attributes:
        valid: False when the frame cannot be read (a depth dropout, a dark or saturated
            image, ...): its wrench is then NaN, never a zero force.
        score: in [0, 1], the share of the sensing surface the front end measured in this frame.
        threshold: the least ``score`` of a valid frame.
        reason: why the frame is invalid ("" when valid).
        measures: ``(name, value)`` pairs of the figures behind the verdict (shares in [0, 1]).
    """

    valid: bool
    score: float
    threshold: float
    reason: str = ""
    measures: tuple = ()

    def __post_init__(self):
        if not isinstance(self.valid, (bool, np.bool_)):
            raise ValueError(f"valid: expected a bool, got {self.valid!r}")
        object.__setattr__(self, "valid", bool(self.valid))
        for name in ("score", "threshold"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0.0 <= value <= 1.0):
                raise ValueError(f"{name}: expected a share in [0, 1], got {value!r}")
            object.__setattr__(self, name, float(value))
        if not self.valid and not self.reason:
            raise ValueError("reason: an invalid reading must say why")

    def as_dict(self) -> dict:
        return {"valid": self.valid, "score": self.score, "threshold": self.threshold, "reason": self.reason,
                **dict(self.measures)}


@dataclass(frozen=True)
class TactileReading:
    """A contact measurement from one tactile sensor at one instant.

    Attributes:
        sensor: sensor kind, one of ``KNOWN_SENSORS``.
        points: (N, 3) float64, m. Contact points in the sensor frame; N may be 0.
        wrench: (6,) float64, ``[Fx, Fy, Fz, Tx, Ty, Tz]`` in N and N*m, the load the
            environment applies to the sensor, in the sensor frame.
        pressure: (N,) float64, Pa, normal pressure at each point, or None when unknown.
        pose: (4, 4) float64, world_from_sensor rigid transform (identity when unknown).
        timestamp: s.
        quality: the front end's `ReadingQuality` of this frame, or None when the sensor path
            does not assess one (the simulations). An invalid reading has a NaN wrench and no
            points: a frame the sensor could not see is never read as zero force.
    """

    sensor: str
    points: np.ndarray
    wrench: np.ndarray
    pressure: np.ndarray | None = None
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))
    timestamp: float = 0.0
    quality: ReadingQuality | None = None

    def __post_init__(self):
        if self.sensor not in KNOWN_SENSORS:
            raise ValueError(f"sensor: expected one of {KNOWN_SENSORS}, got {self.sensor!r}")
        if self.quality is not None and not isinstance(self.quality, ReadingQuality):
            raise ValueError(f"quality: expected a ReadingQuality or None, got {type(self.quality).__name__}")
        if not self.valid:
            wrench = np.array(self.wrench, dtype=np.float64, copy=True)
            if wrench.shape != (6,) or not np.all(np.isnan(wrench)) or np.size(self.points):
                raise ValueError("wrench, points: an invalid reading carries a NaN (6,) wrench and no points")
            wrench.flags.writeable = False
            points = np.zeros((0, 3))
            points.flags.writeable = False
            object.__setattr__(self, "wrench", wrench)
            object.__setattr__(self, "points", points)
            object.__setattr__(self, "pressure", None)
            self._check_pose_and_time()
            return
        points = _frozen_array("points", self.points, (-1, 3))
        if points.size == 0:
            points = np.zeros((0, 3))
            points.flags.writeable = False
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "wrench", _frozen_array("wrench", self.wrench, (6,)))
        if self.pressure is not None:
            pressure = _frozen_array("pressure", self.pressure, (-1,))
            if pressure.shape[0] != points.shape[0]:
                raise ValueError(
                    f"pressure: expected one value per point ({points.shape[0]}), got {pressure.shape[0]}"
                )
            object.__setattr__(self, "pressure", pressure)
        self._check_pose_and_time()

    def _check_pose_and_time(self) -> None:
        pose = _frozen_array("pose", self.pose, (4, 4))
        rotation = pose[:3, :3]
        if not np.allclose(pose[3], [0, 0, 0, 1]) or not np.allclose(
            rotation.T @ rotation, np.eye(3), atol=1e-6
        ) or np.linalg.det(rotation) < 0:
            raise ValueError("pose: expected a rigid (4, 4) transform with a proper rotation and last row [0, 0, 0, 1]")
        object.__setattr__(self, "pose", pose)
        if not np.isfinite(self.timestamp):
            raise ValueError(f"timestamp: expected a finite time in s, got {self.timestamp!r}")
        object.__setattr__(self, "timestamp", float(self.timestamp))

    @classmethod
    def invalid(cls, sensor: str, quality: ReadingQuality, pose=None, timestamp: float = 0.0) -> "TactileReading":
        """The reading of a frame the sensor could not see: NaN wrench, no points, the verdict."""
        if quality.valid:
            raise ValueError("quality: expected an invalid verdict for an invalid reading")
        return cls(sensor, np.zeros((0, 3)), np.full(6, np.nan), None, np.eye(4) if pose is None else pose,
                   timestamp, quality)

    @property
    def valid(self) -> bool:
        """False when the front end judged the frame unreadable (see `ReadingQuality`)."""
        return self.quality is None or self.quality.valid

    @property
    def in_contact(self) -> bool:
        """True when the sensor reports at least one contact point (never for an invalid reading)."""
        return self.points.shape[0] > 0

    @property
    def force(self) -> np.ndarray:
        """(3,) N, the force part of the wrench."""
        return self.wrench[:3]

    @property
    def torque(self) -> np.ndarray:
        """(3,) N*m, the torque part of the wrench."""
        return self.wrench[3:]

    def points_world(self) -> np.ndarray:
        """(N, 3) float64, m: the contact points in the world frame."""
        return self.points @ self.pose[:3, :3].T + self.pose[:3, 3]

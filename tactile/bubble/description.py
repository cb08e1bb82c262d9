"""The sensor description of a soft bubble: camera, mesh frame, rim, pressure units, F/T mount.

A description is a JSON file (``data/sensors/*.json``, format version 1)::

    camera:        width, height (px), pinhole_fx_fy_cx_cy (px), camera_from_mesh (4x4),
                   depth_unit_m (m per depth count), color_order ("BGR")
    rim:           plane_z_m, centre_xy_m (2,), semi_axes_m (2,)  (an axis-aligned ellipse in
                   the mesh-frame plane z = plane_z_m); optional indices of the dome's rim
    mesh:          generator "fem.elliptic_dome", n_vertices, and the initial height / bulge
                   from which the reference mesh is fitted to the reference depth
    pressure:      column (of frames.csv), to_pa (Pa per unit), absolute (bool),
                   optional plausible_range_pa (2,)
    force_torque:  optional; columns (6 names), sensor_from_ft_rotation (3x3),
                   force_bias_n (3,), torque_bias_nm (3,), calibrate_mount (bool: the rotation
                   and bias are only nominal and calibration fits them)

A wrist F/T reading ``g`` maps into the sensor's mesh frame as ``R (g - bias)``, applied to
the force and the torque parts alike (the torque keeps the F/T's own reference point).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from tactile import fields

FORMAT_VERSION = 1
ABSOLUTE_PRESSURE_RANGE_PA = (5.0e4, 2.0e5)  # Pa, any plausible absolute air pressure
RELATIVE_PRESSURE_RANGE_PA = (-2.0e4, 2.0e4)  # Pa, any plausible gauge pressure
DEPTH_UNIT_RANGE_M = (1.0e-6, 1.0e-2)  # m per depth count: a micrometre to a centimetre
DOME_HEIGHT_RANGE_M = (0.005, 0.1)  # m, the dome heights the reference mesh fit searches
MAX_SEMI_AXIS_M = 0.5  # m: a bubble sensor's rim is centimetres across, never metres
MAX_IMAGE_SIDE = 20000  # px


class SensorDescriptionError(ValueError):
    """A sensor description that is missing, malformed or does not fit a recording."""


@dataclass(frozen=True)
class ForceTorqueMount:
    """How a wrist F/T sensor's readings map into the bubble's mesh frame.

    Attributes:
        columns: the six frames.csv columns ``[fx, fy, fz, tx, ty, tz]`` (N, N*m).
        rotation: (3, 3) sensor_from_ft rotation.
        force_bias: (3,) N, subtracted from the F/T force before rotating.
        torque_bias: (3,) N*m, subtracted from the F/T torque before rotating.
        calibrate: True when rotation and bias are nominal and calibration must fit them.
    """

    columns: tuple[str, ...]
    rotation: np.ndarray
    force_bias: np.ndarray
    torque_bias: np.ndarray
    calibrate: bool = False

    def forces_in_sensor(self, ft_forces) -> np.ndarray:
        """(F, 3) N, mesh frame, from raw F/T forces (F, 3) N."""
        return (np.asarray(ft_forces, dtype=np.float64) - self.force_bias) @ self.rotation.T

    def torques_in_sensor(self, ft_torques) -> np.ndarray:
        """(F, 3) N*m, mesh-frame axes, from raw F/T torques (F, 3) N*m."""
        return (np.asarray(ft_torques, dtype=np.float64) - self.torque_bias) @ self.rotation.T

    @classmethod
    def from_dict(cls, data, source: str, name: str = "force_torque", error=None) -> "ForceTorqueMount":
        """Validate a mount section (``columns``, ``sensor_from_ft_rotation``, ``force_bias_n``,
        ``torque_bias_nm``, ``calibrate_mount``); raises ``error`` (default
        `SensorDescriptionError`) naming ``source`` and the field."""
        error = error or SensorDescriptionError
        data = fields.mapping(source, name, data, error)
        columns = fields.required(source, name, data, "columns", error)
        if not isinstance(columns, (list, tuple)) or len(columns) != 6 or len(set(map(str, columns))) != 6 or not all(
                isinstance(c, str) and c for c in columns):
            raise error(f"{source}: {name}.columns: expected 6 distinct column names [fx, fy, fz, tx, ty, tz], "
                        f"got {columns!r}")
        return cls(columns=tuple(columns),
                   rotation=fields.rotation(source, f"{name}.sensor_from_ft_rotation",
                                            fields.required(source, name, data, "sensor_from_ft_rotation", error),
                                            error),
                   force_bias=fields.array(source, f"{name}.force_bias_n", data.get("force_bias_n", [0, 0, 0]),
                                           (3,), -1e3, 1e3, "N", error),
                   torque_bias=fields.array(source, f"{name}.torque_bias_nm", data.get("torque_bias_nm", [0, 0, 0]),
                                            (3,), -1e2, 1e2, "N*m", error),
                   calibrate=fields.boolean(source, f"{name}.calibrate_mount", data.get("calibrate_mount", False),
                                            error))

    def to_dict(self) -> dict:
        return {"columns": list(self.columns), "sensor_from_ft_rotation": self.rotation.tolist(),
                "force_bias_n": self.force_bias.tolist(), "torque_bias_nm": self.torque_bias.tolist(),
                "calibrate_mount": self.calibrate}


@dataclass(frozen=True)
class SensorDescription:
    """A validated soft-bubble sensor description (see the module docstring for the JSON).

    Attributes:
        name: sensor name, e.g. ``"punyo-press"``.
        width, height: px, image size.
        pinhole: (4,) fx, fy, cx, cy in px.
        camera_from_mesh: (4, 4) rigid transform, ``p_cam = T p_mesh``.
        depth_unit_m: m per count of the 16-bit depth images.
        rim_z: m, height of the rim plane in the mesh frame.
        rim_centre: (2,) m. rim_semi_axes: (2,) m, along mesh x and y.
        mesh: the mesh generator's settings (``n_vertices``, initial ``height``, ``bulge``).
        rim_indices: (R,) int or None, the rim vertex indices the generator must give.
        pressure_column: frames.csv column of the air pressure.
        pressure_to_pa: Pa per unit of that column.
        pressure_range_pa: (2,) Pa, plausible range of the converted pressure.
        force_torque: the F/T mount, or None when the recordings carry no ground truth.
        source: where it was read from (for messages).
    """

    name: str
    width: int
    height: int
    pinhole: np.ndarray
    camera_from_mesh: np.ndarray
    depth_unit_m: float
    rim_z: float
    rim_centre: np.ndarray
    rim_semi_axes: np.ndarray
    mesh: dict
    rim_indices: np.ndarray | None
    pressure_column: str
    pressure_to_pa: float
    pressure_range_pa: np.ndarray
    force_torque: ForceTorqueMount | None
    source: str = "<dict>"
    raw: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def mesh_from_camera(self) -> np.ndarray:
        """(4, 4) rigid transform, ``p_mesh = T p_cam``."""
        return np.linalg.inv(self.camera_from_mesh)

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>") -> "SensorDescription":
        """Validate a parsed description; raises `SensorDescriptionError` naming ``source`` and the
        field (missing, of the wrong type, non-finite or out of its physical range)."""
        error = SensorDescriptionError
        data = fields.mapping(source, "(top level)", data, error)
        if data.get("format_version") != FORMAT_VERSION:
            raise error(f"{source}: format_version {data.get('format_version')!r}, expected {FORMAT_VERSION}")
        if data.get("sensor", "bubble") != "bubble":
            raise error(f"{source}: sensor {data.get('sensor')!r} is not a bubble sensor")
        camera, rim, mesh, pressure = (fields.mapping(source, key, fields.required(source, "", data, key, error), error)
                                       for key in ("camera", "rim", "mesh", "pressure"))

        def get(section, section_name, key):
            return fields.required(source, section_name, section, key, error)

        width = fields.number(source, "camera.width", get(camera, "camera", "width"), 1, MAX_IMAGE_SIDE, "px",
                              integer=True, error=error)
        height = fields.number(source, "camera.height", get(camera, "camera", "height"), 1, MAX_IMAGE_SIDE, "px",
                               integer=True, error=error)
        pinhole = fields.array(source, "camera.pinhole_fx_fy_cx_cy", get(camera, "camera", "pinhole_fx_fy_cx_cy"),
                               (4,), unit="px", error=error)
        if np.any(pinhole[:2] <= 0):
            raise error(f"{source}: camera.pinhole_fx_fy_cx_cy: expected positive focal lengths fx, fy px, "
                        f"got {pinhole.tolist()}")
        transform = fields.rigid_transform(source, "camera.camera_from_mesh", get(camera, "camera", "camera_from_mesh"),
                                           error)
        depth_unit = fields.number(source, "camera.depth_unit_m", get(camera, "camera", "depth_unit_m"),
                                   *DEPTH_UNIT_RANGE_M, "m per depth count", error=error)
        rim_z = fields.number(source, "rim.plane_z_m", get(rim, "rim", "plane_z_m"), -1.0, 1.0, "m", error=error)
        centre = fields.array(source, "rim.centre_xy_m", get(rim, "rim", "centre_xy_m"), (2,), -1.0, 1.0, "m", error)
        semi_axes = fields.array(source, "rim.semi_axes_m", get(rim, "rim", "semi_axes_m"), (2,), unit="m",
                                 error=error)
        if np.any(semi_axes <= 0) or np.any(semi_axes > MAX_SEMI_AXIS_M):
            raise error(f"{source}: rim.semi_axes_m: expected two semi-axes in (0, {MAX_SEMI_AXIS_M:g}] m, "
                        f"got {semi_axes.tolist()}")
        from fem.meshes import MAX_DOME_VERTICES

        n_vertices = fields.number(source, "mesh.n_vertices", get(mesh, "mesh", "n_vertices"), 20, MAX_DOME_VERTICES,
                                   integer=True, error=error)
        mesh_settings = {
            "n_vertices": n_vertices,
            "height": fields.number(source, "mesh.height", get(mesh, "mesh", "height"), *DOME_HEIGHT_RANGE_M, "m",
                                    error=error),
            "bulge": fields.number(source, "mesh.bulge", get(mesh, "mesh", "bulge"), 0.0, 1.0, low_open=True,
                                   error=error)}
        if mesh.get("generator", "fem.elliptic_dome") != "fem.elliptic_dome":
            raise error(f"{source}: mesh.generator: expected 'fem.elliptic_dome', got {mesh.get('generator')!r}")
        to_pa = fields.number(source, "pressure.to_pa", get(pressure, "pressure", "to_pa"), 0.0, 1e6, "Pa per unit",
                              low_open=True, error=error)
        column = fields.string(source, "pressure.column", get(pressure, "pressure", "column"), error)
        absolute = fields.boolean(source, "pressure.absolute", pressure.get("absolute", True), error)
        pressure_range = fields.array(source, "pressure.plausible_range_pa", pressure.get(
            "plausible_range_pa", ABSOLUTE_PRESSURE_RANGE_PA if absolute else RELATIVE_PRESSURE_RANGE_PA), (2,),
            unit="Pa", error=error)
        if not pressure_range[0] < pressure_range[1]:
            raise error(f"{source}: pressure.plausible_range_pa: expected [low, high] with low < high Pa, "
                        f"got {pressure_range.tolist()}")
        indices = rim.get("indices")
        rim_indices = None
        if indices is not None:
            rim_indices = np.asarray(indices)
            if rim_indices.ndim != 1 or rim_indices.dtype.kind not in "iu" or len(np.unique(rim_indices)) != len(
                    rim_indices) or (rim_indices.size and (rim_indices.min() < 0 or rim_indices.max() >= n_vertices)):
                raise error(f"{source}: rim.indices: expected distinct vertex indices in [0, {n_vertices}), "
                            f"got {str(indices)[:60]}")
            rim_indices = rim_indices.astype(np.int64)
        mount = None
        if data.get("force_torque") is not None:
            mount = ForceTorqueMount.from_dict(data["force_torque"], source, "force_torque", error)
        name = data.get("name", Path(source).stem)
        return cls(name=fields.string(source, "name", name, error), width=width, height=height,
                   pinhole=pinhole, camera_from_mesh=transform, depth_unit_m=depth_unit, rim_z=rim_z,
                   rim_centre=centre, rim_semi_axes=semi_axes, mesh=mesh_settings, rim_indices=rim_indices,
                   pressure_column=column, pressure_to_pa=to_pa, pressure_range_pa=pressure_range,
                   force_torque=mount, source=source, raw=data)

    def with_force_torque(self, mount: ForceTorqueMount) -> "SensorDescription":
        """A copy with another F/T mount (e.g. the calibrated one)."""
        return replace(self, force_torque=mount)

    def pressure_pa(self, values, source: str = "pressure") -> np.ndarray:
        """(F,) Pa from the recorded pressure column; rejects values outside the plausible range.

        Raises:
            SensorDescriptionError: naming ``source`` when a value is NaN or out of range
                (typically a unit mismatch, e.g. Pa recorded where hPa is described).
        """
        values = np.asarray(values, dtype=np.float64)
        pa = values * self.pressure_to_pa
        k = self._first_implausible(pa)
        if k is not None:
            raise SensorDescriptionError(
                f"{source}: pressure {values.ravel()[k]!r} (x {self.pressure_to_pa} = {pa.ravel()[k]:.6g} Pa) "
                f"outside the plausible range {self._range_text()} of sensor {self.name!r}; "
                f"wrong unit in the recording or the description?")
        return pa

    def check_pressure_pa(self, pa, source: str = "pressure_pa") -> np.ndarray:
        """(F,) float64 absolute pressures already in Pa, checked against the plausible range.

        Raises:
            SensorDescriptionError: naming ``source`` when a value is NaN or out of range
                (e.g. a value in hPa, or a pressure change where an absolute pressure is wanted).
        """
        pa = np.asarray(pa, dtype=np.float64)
        k = self._first_implausible(pa)
        if k is not None:
            raise SensorDescriptionError(
                f"{source}: absolute pressure {pa.ravel()[k]:.6g} Pa outside the plausible range "
                f"{self._range_text()} of sensor {self.name!r}; wrong unit?")
        return pa

    def _first_implausible(self, pa: np.ndarray) -> int | None:
        low, high = self.pressure_range_pa
        bad = ~np.isfinite(pa) | (pa < low) | (pa > high)
        return int(np.flatnonzero(bad.ravel())[0]) if np.any(bad) else None

    def _range_text(self) -> str:
        low, high = self.pressure_range_pa
        return f"[{low:.6g}, {high:.6g}] Pa"


def load_sensor(path: str | os.PathLike) -> SensorDescription:
    """Read and validate a sensor description JSON file.

    Raises:
        SensorDescriptionError: naming the file when it is missing, not JSON or malformed.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as error:
        raise SensorDescriptionError(f"{path}: cannot read the sensor description ({error.strerror})") from error
    except UnicodeDecodeError as error:
        raise SensorDescriptionError(f"{path}: not a text (JSON) file ({error.reason})") from error
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise SensorDescriptionError(f"{path}: not valid JSON ({error})") from error
    return SensorDescription.from_dict(data, source=str(path))

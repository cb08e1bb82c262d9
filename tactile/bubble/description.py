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

FORMAT_VERSION = 1
ABSOLUTE_PRESSURE_RANGE_PA = (5.0e4, 2.0e5)  # Pa, any plausible absolute air pressure


class SensorDescriptionError(ValueError):
    """A sensor description that is missing, malformed or does not fit a recording."""


def _array(source: str, name: str, value, shape: tuple) -> np.ndarray:
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise SensorDescriptionError(f"{source}: {name} must be numeric of shape {shape}, got {value!r}") from error
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise SensorDescriptionError(f"{source}: {name} must be finite of shape {shape}, got {array.shape}")
    array.flags.writeable = False
    return array


def _rotation(source: str, name: str, value) -> np.ndarray:
    rotation = _array(source, name, value, (3, 3))
    if not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
        raise SensorDescriptionError(f"{source}: {name} must be a proper rotation matrix")
    return rotation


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
        """Validate a parsed description; raises `SensorDescriptionError` naming ``source``."""
        if not isinstance(data, dict):
            raise SensorDescriptionError(f"{source}: expected a JSON object")
        if data.get("format_version") != FORMAT_VERSION:
            raise SensorDescriptionError(
                f"{source}: format_version {data.get('format_version')!r}, expected {FORMAT_VERSION}")
        if data.get("sensor", "bubble") != "bubble":
            raise SensorDescriptionError(f"{source}: sensor {data.get('sensor')!r} is not a bubble sensor")
        try:
            camera, rim, mesh, pressure = data["camera"], data["rim"], data["mesh"], data["pressure"]
            width, height = int(camera["width"]), int(camera["height"])
            pinhole = _array(source, "camera.pinhole_fx_fy_cx_cy", camera["pinhole_fx_fy_cx_cy"], (4,))
            transform = _array(source, "camera.camera_from_mesh", camera["camera_from_mesh"], (4, 4))
            _rotation(source, "camera.camera_from_mesh[:3, :3]", transform[:3, :3])
            depth_unit = float(camera["depth_unit_m"])
            rim_z = float(rim["plane_z_m"])
            centre = _array(source, "rim.centre_xy_m", rim["centre_xy_m"], (2,))
            semi_axes = _array(source, "rim.semi_axes_m", rim["semi_axes_m"], (2,))
            n_vertices = int(mesh["n_vertices"])
            mesh_settings = {"n_vertices": n_vertices, "height": float(mesh["height"]),
                             "bulge": float(mesh["bulge"])}
            to_pa = float(pressure["to_pa"])
            column = str(pressure["column"])
        except (KeyError, TypeError, ValueError) as error:
            if isinstance(error, SensorDescriptionError):
                raise
            raise SensorDescriptionError(f"{source}: missing or malformed field ({error!r})") from error
        if mesh.get("generator", "fem.elliptic_dome") != "fem.elliptic_dome":
            raise SensorDescriptionError(f"{source}: mesh.generator must be 'fem.elliptic_dome'")
        if width <= 0 or height <= 0 or depth_unit <= 0 or to_pa <= 0 or np.any(semi_axes <= 0):
            raise SensorDescriptionError(
                f"{source}: camera size, depth_unit_m, pressure.to_pa and rim.semi_axes_m must be positive")
        if pressure.get("absolute", True):
            default_range = ABSOLUTE_PRESSURE_RANGE_PA
        else:
            default_range = (-2.0e4, 2.0e4)
        pressure_range = _array(source, "pressure.plausible_range_pa",
                                pressure.get("plausible_range_pa", default_range), (2,))
        indices = rim.get("indices")
        rim_indices = None if indices is None else np.asarray(indices, dtype=np.int64)
        mount = None
        if data.get("force_torque") is not None:
            ft = data["force_torque"]
            try:
                columns = tuple(str(c) for c in ft["columns"])
                if len(columns) != 6:
                    raise SensorDescriptionError(f"{source}: force_torque.columns must name 6 columns")
                mount = ForceTorqueMount(
                    columns=columns,
                    rotation=_rotation(source, "force_torque.sensor_from_ft_rotation", ft["sensor_from_ft_rotation"]),
                    force_bias=_array(source, "force_torque.force_bias_n", ft.get("force_bias_n", [0, 0, 0]), (3,)),
                    torque_bias=_array(source, "force_torque.torque_bias_nm", ft.get("torque_bias_nm", [0, 0, 0]), (3,)),
                    calibrate=bool(ft.get("calibrate_mount", False)))
            except KeyError as error:
                raise SensorDescriptionError(f"{source}: force_torque is missing {error}") from error
        return cls(name=str(data.get("name", Path(source).stem)), width=width, height=height,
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
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise SensorDescriptionError(f"{path}: not valid JSON ({error})") from error
    return SensorDescription.from_dict(data, source=str(path))

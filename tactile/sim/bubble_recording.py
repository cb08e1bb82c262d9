"""Simulated bubble recordings on disk, in the layout of the real ``punyo-press`` dataset.

A recording directory holds::

    frames.csv          frame, t_s, pressure_hpa, q1_rad..q6_rad, ft_fx_n..ft_tz_nm
    frames/color_NNN.png  (H, W) 8-bit BGR image of the internal camera
    frames/depth_NNN.png  (H, W) 16-bit depth, 0.1 mm units, 0 = no membrane
    camera.npz          ray_x, ray_y (H, W) float32, pinhole_fx_fy_cx_cy (4,)
    ground_truth.npz    per-frame vertices, per-vertex contact forces, net wrench, ...
    sensor.json         the sensor description (also shipped as data/sensors/sim-bubble.json)

Read a recording with `tactile.bubble.open_recording` (the same reader as the real one) and
its simulator's ground truth with `read_ground_truth`. Column meanings for the simulation: ``pressure_hpa`` is the absolute air pressure; there is
no arm, so ``q1_rad``..``q6_rad`` are 0; the ``ft_*`` columns hold the ground-truth contact
wrench on the membrane (the force the indenter applies to the sensor, torque about the mesh
origin) expressed directly in the sensor's mesh frame, so the sensor description maps them
with an identity rotation and zero bias.

A recording is written into a staging folder beside it and moved into place whole
(`tactile.files.atomic_directory`), so a reader never sees a half-written one.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tactile.files import atomic_directory, write_json_atomic

FORMAT_VERSION = 1
DEPTH_UNIT_M = 1.0e-4  # m per depth PNG count (0.1 mm), as in punyo-press
CSV_COLUMNS = ("frame", "t_s", "pressure_hpa", "q1_rad", "q2_rad", "q3_rad", "q4_rad", "q5_rad",
               "q6_rad", "ft_fx_n", "ft_fy_n", "ft_fz_n", "ft_tx_nm", "ft_ty_nm", "ft_tz_nm")
GROUND_TRUTH_KEYS = ("format_version", "t_s", "phase", "phase_names", "vertices",
                     "reference_vertices", "rest_vertices", "triangles", "rim", "texcoords",
                     "vertex_forces", "net_wrench", "pressure_pa", "reference_pressure_pa",
                     "servo_force", "indenter_pose", "penetration_m", "n_contacts", "max_speed",
                     "parameters")


def sensor_description(config, camera, rim: np.ndarray) -> dict:
    """The simulated sensor's description (JSON-ready dict).

    Args:
        config: the `tactile.sim.bubble.BubbleSimConfig` of the simulation.
        camera: the `tactile.sim.bubble_camera.BubbleCamera`.
        rim: (R,) int, rim vertex indices of ``config.mesh()``.
    """
    camera_from_mesh = np.eye(4)
    camera_from_mesh[:3, :3] = camera.rotation
    return {
        "format_version": FORMAT_VERSION,
        "name": "sim-bubble",
        "sensor": "bubble",
        "frame": "mesh frame of the membrane; p_cam = camera_from_mesh @ p_mesh",
        "camera": {
            "width": int(camera.width), "height": int(camera.height),
            "pinhole_fx_fy_cx_cy": [camera.fx, camera.fy, camera.cx, camera.cy],
            "camera_from_mesh": camera_from_mesh.tolist(),
            "mesh_from_camera": np.linalg.inv(camera_from_mesh).tolist(),
            "depth_unit_m": DEPTH_UNIT_M, "color_order": "BGR",
        },
        "rim": {
            "plane_z_m": config.rim_z, "centre_xy_m": list(config.centre),
            "semi_axes_m": list(config.semi_axes), "indices": [int(i) for i in rim],
        },
        "mesh": {
            "generator": "fem.elliptic_dome",
            "n_vertices": int(config.n_vertices), "semi_axes": list(config.semi_axes),
            "height": config.dome_height, "bulge": config.bulge, "rim_z": config.rim_z,
            "centre": list(config.centre),
        },
        "pressure": {"column": "pressure_hpa", "unit": "hPa", "to_pa": 100.0, "absolute": True},
        "force_torque": {
            "columns": list(CSV_COLUMNS[9:]),
            "quantity": "contact wrench on the membrane, torque about the mesh origin",
            "sensor_from_ft_rotation": np.eye(3).tolist(),
            "force_bias_n": [0.0, 0.0, 0.0], "torque_bias_nm": [0.0, 0.0, 0.0],
        },
        "membrane": {"stiffness_n_per_m": config.stiffness, "poisson": config.poisson,
                     "young_pa": config.young, "thickness_m": config.thickness},
        "simulation": config.to_dict(),
    }


def depth_to_png(depth: np.ndarray) -> np.ndarray:
    """(H, W) uint16 depth counts of 0.1 mm from a depth in m (0 stays 0)."""
    counts = np.rint(np.asarray(depth) / DEPTH_UNIT_M)
    if np.any(counts > np.iinfo(np.uint16).max):
        raise ValueError("depth: values beyond 6.5535 m do not fit a 16-bit 0.1 mm depth image")
    return counts.astype(np.uint16)


def write_recording(directory: str | os.PathLike, colours: list, depths: list, result, reference,
                    camera, description: dict, mesh: dict, parameters: dict) -> Path:
    """Write one simulated press as a recording directory (atomically).

    Args:
        directory: the recording directory to create or replace.
        colours: F images (H, W, 3) uint8 BGR. depths: F images (H, W) float64, m.
        result: the `tactile.sim.bubble.PressResult` (F frames).
        reference: the `tactile.sim.bubble.ReferenceState` it started from.
        camera: the `tactile.sim.bubble_camera.BubbleCamera` that made the images.
        description: the sensor description (`sensor_description`).
        mesh: ``triangles`` (T, 3), ``rim`` (R,), ``texcoords`` (M, 2).
        parameters: JSON-ready parameters that made the recording (config, indenter, plan, seed).
    """
    import cv2

    from tactile.sim.bubble import PHASES

    directory = Path(directory)
    n = len(result.t)
    if len(colours) != n or len(depths) != n:
        raise ValueError(f"colours, depths: expected {n} images each, got {len(colours)} and {len(depths)}")
    with atomic_directory(directory) as staging:
        (staging / "frames").mkdir()
        for k in range(n):
            if not cv2.imwrite(str(staging / "frames" / f"color_{k:03d}.png"), colours[k]):
                raise OSError(f"could not write frames/color_{k:03d}.png")
            if not cv2.imwrite(str(staging / "frames" / f"depth_{k:03d}.png"), depth_to_png(depths[k])):
                raise OSError(f"could not write frames/depth_{k:03d}.png")
        with open(staging / "frames.csv", "w", newline="") as stream:
            writer = csv.writer(stream)
            writer.writerow(CSV_COLUMNS)
            for k in range(n):
                writer.writerow([k, f"{result.t[k] - result.t[0]:.6f}", f"{result.pressure[k] / 100.0:.6f}",
                                 *["0.0"] * 6, *(f"{value:.9f}" for value in result.net_wrench[k])])
        ray_x, ray_y = camera.rays()
        np.savez_compressed(staging / "camera.npz", ray_x=ray_x, ray_y=ray_y,
                 pinhole_fx_fy_cx_cy=np.array([camera.fx, camera.fy, camera.cx, camera.cy]))
        np.savez_compressed(
            staging / "ground_truth.npz", format_version=np.int64(FORMAT_VERSION),
            t_s=result.t - result.t[0], phase=result.phase, phase_names=np.array(PHASES),
            vertices=result.vertices.astype(np.float32),
            reference_vertices=reference.vertices, rest_vertices=reference.rest_vertices,
            triangles=np.asarray(mesh["triangles"]), rim=np.asarray(mesh["rim"]),
            texcoords=np.asarray(mesh["texcoords"]), vertex_forces=result.vertex_forces,
            net_wrench=result.net_wrench, pressure_pa=result.pressure,
            reference_pressure_pa=np.float64(reference.pressure), servo_force=result.servo_force,
            indenter_pose=result.indenter_pose, penetration_m=result.penetration,
            n_contacts=result.n_contacts, max_speed=result.max_speed,
            parameters=np.array(json.dumps(parameters)))
        write_json_atomic(staging / "sensor.json", description)
    return directory


@dataclass(frozen=True)
class GroundTruth:
    """The simulator's ground truth of one recording, mesh frame, SI units (F frames, M vertices).

    Attributes:
        t_s: (F,) s. phase: (F,) int into ``phase_names``.
        vertices: (F, M, 3) m. reference_vertices, rest_vertices: (M, 3) m.
        triangles: (T, 3). rim: (R,). texcoords: (M, 2).
        vertex_forces: (F, M, 3) N, contact force on each vertex.
        net_wrench: (F, 6) N, N*m on the membrane about the mesh origin.
        pressure_pa: (F,) Pa absolute. reference_pressure_pa: Pa absolute.
        servo_force: (F, 3) N on the indenter. indenter_pose: (F, 4, 4).
        penetration_m: (F,) m. n_contacts: (F,). max_speed: (F,) m/s.
        parameters: dict, what made the recording.
    """

    t_s: np.ndarray
    phase: np.ndarray
    phase_names: tuple
    vertices: np.ndarray
    reference_vertices: np.ndarray
    rest_vertices: np.ndarray
    triangles: np.ndarray
    rim: np.ndarray
    texcoords: np.ndarray
    vertex_forces: np.ndarray
    net_wrench: np.ndarray
    pressure_pa: np.ndarray
    reference_pressure_pa: float
    servo_force: np.ndarray
    indenter_pose: np.ndarray
    penetration_m: np.ndarray
    n_contacts: np.ndarray
    max_speed: np.ndarray
    parameters: dict

    @property
    def displacements(self) -> np.ndarray:
        """(F, M, 3) m, vertex displacements from the inflated, contact-free reference."""
        return self.vertices.astype(np.float64) - self.reference_vertices


def _require(path: Path) -> Path:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing from the recording")
    return path


def read_ground_truth(directory: str | os.PathLike) -> GroundTruth:
    """Load ``ground_truth.npz`` of a simulated recording; rejects missing keys and other versions."""
    path = _require(Path(directory) / "ground_truth.npz")
    try:
        with np.load(path, allow_pickle=False) as archive:
            data = {key: archive[key] for key in archive.files}
    except (OSError, ValueError) as error:
        raise ValueError(f"{path}: not a readable npz archive ({error})") from error
    missing = [key for key in GROUND_TRUTH_KEYS if key not in data]
    if missing:
        raise ValueError(f"{path}: missing keys {missing}")
    if int(data["format_version"]) != FORMAT_VERSION:
        raise ValueError(f"{path}: format_version {int(data['format_version'])}, expected {FORMAT_VERSION}")
    n = len(data["t_s"])
    for key in ("vertices", "vertex_forces", "net_wrench", "pressure_pa"):
        if len(data[key]) != n or not np.all(np.isfinite(data[key])):
            raise ValueError(f"{path}: {key} must have {n} finite frames")
    data.pop("format_version")
    data["phase_names"] = tuple(str(name) for name in data["phase_names"])
    data["reference_pressure_pa"] = float(data["reference_pressure_pa"])
    data["parameters"] = json.loads(str(data["parameters"]))
    return GroundTruth(**data)

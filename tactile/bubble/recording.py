"""Reading a soft-bubble recording in the ``punyo-press`` layout.

A recording directory holds::

    frames.csv             one row per frame: frame, t_s, the pressure column, optional F/T columns
    frames/color_NNN.png   (H, W, 3) uint8 image of the internal camera (BGR as cv2 reads it)
    frames/depth_NNN.png   (H, W) uint16 depth in the description's depth unit, 0 = no depth
    camera.npz             ray_x, ray_y (H, W) float: pixel point = (ray_x z, ray_y z, z), z in m

Any number of frames is accepted; every frame listed in frames.csv must have both images.
Rows are taken in frame-number order (a file written in another order is sorted), and the
times must then increase: a file whose order of frame numbers disagrees with its times is
refused rather than guessed at. Images are read on demand and checked against the camera
model's size.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tactile.bubble.description import SensorDescription, SensorDescriptionError


class RecordingError(ValueError):
    """A recording that is missing files, corrupt, or inconsistent."""


@dataclass(frozen=True)
class Recording:
    """An opened recording (images are loaded per frame).

    Attributes:
        directory: the recording directory.
        table: column name -> (F,) float64, from frames.csv.
        ray_x, ray_y: (H, W) float64 camera rays (dimensionless, per metre of depth).
    """

    directory: Path
    table: dict
    ray_x: np.ndarray
    ray_y: np.ndarray

    @property
    def n_frames(self) -> int:
        return len(self.table["frame"])

    @property
    def frames(self) -> np.ndarray:
        """(F,) int, the frame numbers in frames.csv order."""
        return self.table["frame"].astype(np.int64)

    @property
    def times(self) -> np.ndarray:
        """(F,) s, time of each frame."""
        return self.table["t_s"]

    @property
    def image_shape(self) -> tuple[int, int]:
        return self.ray_x.shape

    def color_path(self, frame: int) -> Path:
        return self.directory / "frames" / f"color_{int(frame):03d}.png"

    def depth_path(self, frame: int) -> Path:
        return self.directory / "frames" / f"depth_{int(frame):03d}.png"

    def color(self, frame: int) -> np.ndarray:
        """(H, W, 3) uint8 image of ``frame``."""
        image = _read_image(self.color_path(frame), self.image_shape, channels=3)
        if image.dtype != np.uint8:
            raise RecordingError(f"{self.color_path(frame)}: expected an 8-bit colour image, got {image.dtype}")
        return image

    def depth_counts(self, frame: int) -> np.ndarray:
        """(H, W) uint16 raw depth counts of ``frame`` (0 = no depth)."""
        image = _read_image(self.depth_path(frame), self.image_shape, channels=1)
        if image.dtype != np.uint16:
            raise RecordingError(f"{self.depth_path(frame)}: expected a 16-bit depth image, got {image.dtype}")
        return image

    def depth(self, frame: int, unit_m: float) -> np.ndarray:
        """(H, W) float64 depth of ``frame``, m (0 = no depth), for counts of ``unit_m`` m."""
        return self.depth_counts(frame).astype(np.float64) * unit_m

    def points(self, frame: int, unit_m: float) -> np.ndarray:
        """(H, W, 3) float64 organised point cloud of ``frame`` in the camera frame, m
        (``(ray_x z, ray_y z, z)``; pixels without depth are at the origin)."""
        z = self.depth(frame, unit_m)
        return np.stack([self.ray_x * z, self.ray_y * z, z], axis=-1)

    def column(self, name: str) -> np.ndarray:
        """(F,) float64 values of a frames.csv column."""
        if name not in self.table:
            raise RecordingError(f"{self.directory / 'frames.csv'}: has no column {name!r}")
        return self.table[name]

    def has_columns(self, names) -> bool:
        return all(name in self.table for name in names)

    def check_fits(self, description: SensorDescription) -> None:
        """Raise `SensorDescriptionError` naming both files when the description does not fit.

        Checks the image size, the pressure column and its unit range, and the F/T columns.
        """
        if self.image_shape != (description.height, description.width):
            raise SensorDescriptionError(
                f"{description.source}: describes {description.width}x{description.height} px images but "
                f"{self.directory / 'camera.npz'} has {self.image_shape[1]}x{self.image_shape[0]}")
        if description.pressure_column not in self.table:
            raise SensorDescriptionError(
                f"{description.source}: pressure column {description.pressure_column!r} is not in "
                f"{self.directory / 'frames.csv'}")
        description.pressure_pa(self.table[description.pressure_column],
                                source=f"{self.directory / 'frames.csv'} column {description.pressure_column!r}")
        if description.force_torque is not None and not self.has_columns(description.force_torque.columns):
            missing = [c for c in description.force_torque.columns if c not in self.table]
            raise SensorDescriptionError(
                f"{description.source}: F/T columns {missing} are not in {self.directory / 'frames.csv'}")


def _read_image(path: Path, shape: tuple[int, int], channels: int) -> np.ndarray:
    import cv2

    if not path.is_file():
        raise RecordingError(f"{path}: missing frame image")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise RecordingError(f"{path}: corrupt or unreadable image")
    got = 1 if image.ndim == 2 else image.shape[2]
    if image.shape[:2] != tuple(shape) or got != channels:
        raise RecordingError(f"{path}: expected {shape[1]}x{shape[0]} px with {channels} channel(s), "
                             f"got {image.shape[1]}x{image.shape[0]} with {got}")
    return image


def open_recording(directory: str | os.PathLike) -> Recording:
    """Open a recording directory: parse frames.csv and camera.npz, check every frame's images exist.

    Raises:
        RecordingError: naming the file that is missing, corrupt or inconsistent.
    """
    directory = Path(directory)
    csv_path = directory / "frames.csv"
    if not csv_path.is_file():
        raise RecordingError(f"{csv_path}: missing (is {directory} a recording directory?)")
    try:
        with open(csv_path, newline="") as stream:
            rows = [row for row in csv.reader(stream) if row]
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise RecordingError(f"{csv_path}: cannot read it as CSV ({error})") from error
    if len(rows) < 2:
        raise RecordingError(f"{csv_path}: no frames")
    header = [name.strip() for name in rows[0]]
    for required in ("frame", "t_s"):
        if required not in header:
            raise RecordingError(f"{csv_path}: has no column {required!r}")
    try:
        values = np.array(rows[1:], dtype=np.float64)
    except ValueError as error:
        raise RecordingError(f"{csv_path}: non-numeric or ragged rows ({error})") from error
    if values.ndim != 2 or values.shape[1] != len(header):
        raise RecordingError(f"{csv_path}: rows do not all have the {len(header)} header columns")
    table = {name: values[:, k] for k, name in enumerate(header)}
    frames = table["frame"]
    if np.any(frames != np.round(frames)) or np.any(frames < 0) or len(np.unique(frames)) != len(frames):
        raise RecordingError(f"{csv_path}: the frame column must hold distinct non-negative integers")
    if not np.all(np.isfinite(table["t_s"])):
        raise RecordingError(f"{csv_path}: t_s has NaN or inf")
    order = np.argsort(frames, kind="stable")
    if np.any(order != np.arange(len(order))):
        table = {name: column[order] for name, column in table.items()}
    steps = np.diff(table["t_s"])
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        f, t = table["frame"], table["t_s"]
        raise RecordingError(f"{csv_path}: t_s does not increase with the frame number (frame {int(f[k + 1])} at "
                             f"{t[k + 1]:.6g} s is not after frame {int(f[k])} at {t[k]:.6g} s); the order of the "
                             "frames is ambiguous")
    camera_path = directory / "camera.npz"
    if not camera_path.is_file():
        raise RecordingError(f"{camera_path}: missing camera model")
    try:
        with np.load(camera_path, allow_pickle=False) as camera:
            ray_x = np.asarray(camera["ray_x"], dtype=np.float64)
            ray_y = np.asarray(camera["ray_y"], dtype=np.float64)
    except Exception as error:  # numpy raises BadZipFile, EOFError, KeyError, ValueError ... for a damaged file
        raise RecordingError(f"{camera_path}: not a readable camera model with ray_x and ray_y "
                             f"({type(error).__name__}: {error})") from error
    if ray_x.ndim != 2 or ray_x.shape != ray_y.shape or not (np.all(np.isfinite(ray_x)) and np.all(np.isfinite(ray_y))):
        raise RecordingError(f"{camera_path}: ray_x and ray_y must be finite (H, W) arrays of one shape")
    recording = Recording(directory=directory, table=table, ray_x=ray_x, ray_y=ray_y)
    for frame in recording.frames:
        for path in (recording.color_path(frame), recording.depth_path(frame)):
            if not path.is_file():
                raise RecordingError(f"{path}: missing frame image (frame {frame} is listed in {csv_path})")
    return recording

"""The GelSight linear adjustment as applied at inference: an affine wrench map and its file.

``w_adjusted = A @ w_cnn + b`` with ``A`` (6, 6) and ``b`` (6,); fitted by least squares in
`calibration.gelsight_adjustment`. Saved as JSON (format version, the map and the parameters
that made it), written atomically. numpy only: importing this loads no torch, MuJoCo or OpenCV.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tactile.files import write_json_atomic

FORMAT_VERSION = 1
KIND = "gelsight_adjustment"


def wrench_rows(name: str, value) -> np.ndarray:
    """``value`` as a finite (N, 6) float array of wrenches, or ValueError naming ``name``."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name}: expected an (N, 6) array of wrenches in N and N*m, got {type(value).__name__}") \
            from error
    if array.ndim != 2 or array.shape[1] != 6:
        raise ValueError(f"{name}: expected shape (N, 6) in N and N*m, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: expected finite wrenches, got NaN or inf")
    return array


@dataclass(frozen=True)
class GelSightAdjustment:
    """Affine wrench map. ``matrix``: (6, 6) dimensionless/m/1/m blocks; ``bias``: (6,) N, N*m."""

    matrix: np.ndarray
    bias: np.ndarray

    def __post_init__(self):
        matrix = np.array(self.matrix, dtype=np.float64)
        bias = np.array(self.bias, dtype=np.float64)
        if matrix.shape != (6, 6) or not np.all(np.isfinite(matrix)):
            raise ValueError(f"matrix: expected a finite (6, 6) array, got shape {matrix.shape}")
        if bias.shape != (6,) or not np.all(np.isfinite(bias)):
            raise ValueError(f"bias: expected a finite (6,) array in N and N*m, got shape {bias.shape}")
        matrix.flags.writeable = False
        bias.flags.writeable = False
        object.__setattr__(self, "matrix", matrix)
        object.__setattr__(self, "bias", bias)

    @classmethod
    def identity(cls) -> "GelSightAdjustment":
        """The map that changes nothing."""
        return cls(np.eye(6), np.zeros(6))

    def apply(self, wrenches) -> np.ndarray:
        """(6,) or (N, 6) N, N*m -> the adjusted wrench(es), same shape."""
        single = np.ndim(wrenches) == 1
        rows = wrench_rows("wrenches", np.atleast_2d(wrenches))
        adjusted = rows @ self.matrix.T + self.bias
        return adjusted[0] if single else adjusted


def save_adjustment(path, adjustment: GelSightAdjustment, metadata: dict | None = None) -> Path:
    """Write ``adjustment`` (and ``metadata``: what it was fitted on) as JSON, atomically."""
    payload = {"format_version": FORMAT_VERSION, "kind": KIND, "matrix": adjustment.matrix.tolist(),
               "bias": adjustment.bias.tolist(), "metadata": metadata or {}}
    return write_json_atomic(path, payload)


def load_adjustment(path) -> GelSightAdjustment:
    """Read a file written by ``save_adjustment``; ``ValueError`` when missing or corrupt."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"adjustment: no file at {str(path)!r}")
    try:
        payload = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"adjustment: {str(path)!r} is not valid JSON: {error}") from error
    if not isinstance(payload, dict) or payload.get("kind") != KIND or payload.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"adjustment: {str(path)!r} is not a {KIND} file of format {FORMAT_VERSION}")
    try:
        return GelSightAdjustment(payload["matrix"], payload["bias"])
    except KeyError as error:
        raise ValueError(f"adjustment: {str(path)!r} has no {error.args[0]!r} field") from error
    except ValueError as error:
        raise ValueError(f"adjustment: {str(path)!r}: {error}") from error

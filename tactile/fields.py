"""Checks of the fields of the files that configure a run (sensor descriptions, calibrations,
dataset metadata): every message names the file and the field, what was expected and what came.

``source`` is the file (or ``"<dict>"``), ``name`` the field's dotted path in it
(``"camera.depth_unit_m"``, ``"force_torque_mount.force_bias_n"``). Each check raises
`FieldError` (a ``ValueError``), or the ``error`` class the caller gives (a subclass of it,
e.g. `tactile.bubble.SensorDescriptionError`).
"""

from __future__ import annotations

import numbers

import numpy as np


class FieldError(ValueError):
    """A field of a configuration file that is missing, of the wrong type or out of range."""


def _fail(error, source: str, name: str, expected: str, value) -> None:
    shown = repr(value)
    if len(shown) > 80:
        shown = shown[:77] + "..."
    raise error(f"{source}: {name}: expected {expected}, got {shown}")


def mapping(source: str, name: str, value, error=FieldError) -> dict:
    """``value`` when it is a JSON object (dict)."""
    if not isinstance(value, dict):
        _fail(error, source, name, "a JSON object", value)
    return value


def required(source: str, name: str, data: dict, key: str, error=FieldError):
    """``data[key]``, or an error naming ``name.key`` as missing."""
    if key not in data:
        raise error(f"{source}: {name + '.' if name else ''}{key}: missing")
    return data[key]


def known_keys(source: str, name: str, data: dict, allowed, error=FieldError) -> None:
    """Refuse keys of ``data`` outside ``allowed`` (a misspelt setting is not silently ignored)."""
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise error(f"{source}: {name + ': ' if name else ''}unknown field(s) {unknown}; expected some of "
                    f"{sorted(allowed)}")


def number(source: str, name: str, value, low: float | None = None, high: float | None = None,
           unit: str = "", integer: bool = False, low_open: bool = False, error=FieldError) -> float:
    """``value`` as a finite float (or int, with ``integer``) in ``[low, high]`` (``(low, high]`` with
    ``low_open``); ``unit`` is named in the message."""
    kind = "an integer" if integer else "a finite number"
    bounds = ""
    if low is not None or high is not None:
        left = "(" if low_open else "["
        bounds = f" in {left}{'-inf' if low is None else f'{low:g}'}, {'inf' if high is None else f'{high:g}'}]"
    expected = f"{kind}{bounds}{' ' + unit if unit else ''}"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        _fail(error, source, name, expected, value)
    try:
        number_ = float(value)
    except OverflowError:  # an integer beyond any float
        number_ = float("inf")
    if not np.isfinite(number_) or (integer and not number_.is_integer()):
        _fail(error, source, name, expected, value)
    if low is not None and (number_ <= low if low_open else number_ < low):
        _fail(error, source, name, expected, value)
    if high is not None and number_ > high:
        _fail(error, source, name, expected, value)
    return int(number_) if integer else number_


def array(source: str, name: str, value, shape: tuple, low: float | None = None, high: float | None = None,
          unit: str = "", error=FieldError) -> np.ndarray:
    """``value`` as a read-only finite float64 array of ``shape``, each entry in ``[low, high]``."""
    expected = f"finite numbers of shape {shape}{' in ' + unit if unit else ''}"
    try:
        result = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        _fail(error, source, name, expected, value)
    if result.shape != tuple(shape) or not np.all(np.isfinite(result)):
        _fail(error, source, name, expected, value)
    if (low is not None and np.any(result < low)) or (high is not None and np.any(result > high)):
        _fail(error, source, name, f"{expected}, each in [{low}, {high}]", value)
    result.flags.writeable = False
    return result


def rotation(source: str, name: str, value, error=FieldError) -> np.ndarray:
    """``value`` as a proper (3, 3) rotation matrix (orthonormal, determinant +1, to 1e-6)."""
    matrix = array(source, name, value, (3, 3), error=error)
    if not np.allclose(matrix.T @ matrix, np.eye(3), atol=1e-6) or np.linalg.det(matrix) < 0:
        _fail(error, source, name, "a proper rotation matrix (orthonormal rows, determinant +1)", value)
    return matrix


def rigid_transform(source: str, name: str, value, error=FieldError) -> np.ndarray:
    """``value`` as a (4, 4) rigid transform: a proper rotation, a finite translation, last row [0 0 0 1]."""
    matrix = array(source, name, value, (4, 4), error=error)
    rotation(source, f"{name}[:3, :3]", matrix[:3, :3], error=error)
    if not np.allclose(matrix[3], [0.0, 0.0, 0.0, 1.0]):
        _fail(error, source, f"{name}[3]", "[0, 0, 0, 1]", matrix[3].tolist())
    return matrix


def string(source: str, name: str, value, error=FieldError) -> str:
    """``value`` when it is a non-empty string."""
    if not isinstance(value, str) or not value:
        _fail(error, source, name, "a non-empty string", value)
    return value


def boolean(source: str, name: str, value, error=FieldError) -> bool:
    """``value`` when it is a JSON boolean."""
    if not isinstance(value, bool):
        _fail(error, source, name, "true or false", value)
    return value

"""Every file the tools write goes through here: atomically, with the mode a plain ``open()`` gives.

A reader never sees a half-written file and a failure leaves none behind: each writer fills a
temporary file beside the target and renames it onto the target. The temporary file is
created with mode ``0o666`` less the process umask, exactly as ``open(path, "w")`` would
create the target, so other users of a shared lab machine can read what the tools wrote
(``tempfile.mkstemp`` would make every output owner-only, 0600). Folders written as a whole
(`atomic_directory`) get ``0o777`` less the umask, as ``mkdir`` gives.
"""

from __future__ import annotations

import io
import json
import os
import secrets
import shutil
from contextlib import contextmanager
from pathlib import Path


def _temporary_sibling(path: Path, suffix: str = "") -> Path:
    """An unused name beside ``path``, hidden (leading dot), keeping ``suffix``."""
    return path.with_name(f".{path.stem}.{secrets.token_hex(6)}.tmp{suffix}")


@contextmanager
def atomic_path(path: str | os.PathLike):
    """Yield a new, empty temporary file beside ``path``; on success it is renamed onto ``path``.

    The temporary file keeps the target's suffix, so writers that pick a format from the
    name (matplotlib, OpenCV, numpy) behave as they would on the target. It is created
    with ``O_CREAT | O_EXCL`` and mode ``0o666``, which the kernel reduces by the umask.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = _temporary_sibling(path, path.suffix)
    os.close(os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        yield temporary
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


@contextmanager
def atomic_directory(path: str | os.PathLike):
    """Yield a new, empty staging folder beside ``path``; on success it replaces ``path`` whole.

    An existing ``path`` is moved aside, the staging folder renamed onto it and the old one
    removed, so a reader sees either the old folder or the new one, never a mix.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    staging = _temporary_sibling(path)
    staging.mkdir(0o777)
    try:
        yield staging
        if path.exists():
            retired = _temporary_sibling(path, ".old")
            os.replace(path, retired)
            os.replace(staging, path)
            shutil.rmtree(retired)
        else:
            os.replace(staging, path)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_path(path) as temporary:
        temporary.write_bytes(data)
    return Path(path)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: str | os.PathLike, payload, indent: int = 2, default=None) -> Path:
    """Write ``payload`` as indented JSON (and a final newline) to ``path`` atomically.

    ``default`` converts objects JSON does not know (as in ``json.dumps``).
    """
    return write_text_atomic(path, json.dumps(payload, indent=indent, default=default) + "\n")


def write_npy_atomic(path: str | os.PathLike, array) -> Path:
    """Write one numpy array as ``.npy`` to ``path`` atomically."""
    import numpy as np

    with atomic_path(path) as temporary, open(temporary, "wb") as stream:
        np.save(stream, array, allow_pickle=False)
    return Path(path)


def write_torch_atomic(path: str | os.PathLike, payload) -> Path:
    """``torch.save`` of ``payload`` to ``path`` atomically (serialised in memory first)."""
    import torch

    buffer = io.BytesIO()
    torch.save(payload, buffer)
    return write_bytes_atomic(path, buffer.getvalue())


def write_png_atomic(path: str | os.PathLike, image) -> Path:
    """Write an (H, W, 3) uint8 RGB (or (H, W) grey) image as PNG to ``path`` atomically."""
    import cv2
    import numpy as np

    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
        raise ValueError(f"image: expected an (H, W, 3) or (H, W) uint8 array, got {image.dtype} of shape "
                         f"{image.shape}")
    ok, encoded = cv2.imencode(".png", image[..., ::-1] if image.ndim == 3 else image)
    if not ok:
        raise ValueError(f"image: could not encode an array of shape {image.shape} as PNG")
    return write_bytes_atomic(path, encoded.tobytes())


def save_figure_atomic(figure, path: str | os.PathLike, **savefig_options) -> Path:
    """Write a matplotlib figure to ``path`` atomically (the format follows the suffix).

    ``savefig_options`` go to ``Figure.savefig`` (e.g. ``dpi``, ``bbox_inches``).
    """
    with atomic_path(path) as temporary:
        figure.savefig(temporary, **savefig_options)
    return Path(path)


def portable_path(path: str | os.PathLike) -> str:
    """``path`` relative to the working directory when inside it, else its name: what files
    written by the tools record, so that they carry no machine's absolute paths."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return Path(path).name

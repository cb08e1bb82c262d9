"""Every file the tools write goes through here: atomically, with the mode a plain ``open()`` gives.

A reader never sees a half-written file and a failure leaves none behind: each writer fills a
temporary file beside the target and renames it onto the target. The temporary file is
created with mode ``0o666`` less the process umask, exactly as ``open(path, "w")`` would
create the target, so other users of a shared lab machine can read what the tools wrote
(``tempfile.mkstemp`` would make every output owner-only, 0600). Folders written as a whole
(`atomic_directory`) get ``0o777`` less the umask, as ``mkdir`` gives.

A command's output folder holds one run's set of files (`replace_output_set`): a re-run stages
its whole set beside the folder and swaps it in, so the folder never mixes two runs, and an
interrupted run (Ctrl-C, SIGTERM: see `tactile.commands`) leaves the earlier set as it was.
Ctrl-C and SIGTERM are held back while a swap is under way (`deferred_signals`).
"""

from __future__ import annotations

import csv
import fnmatch
import io
import json
import os
import secrets
import shutil
import signal
import threading
from contextlib import contextmanager
from pathlib import Path

HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM)
WORKING_DIRECTORY_REFUSED = "is the working directory or holds it; give an output folder of its own"


@contextmanager
def deferred_signals():
    """Hold Ctrl-C and SIGTERM back while the block runs (a rename pair, a clean-up), then act on
    them: a commit is never cut between its steps. Outside the main thread it does nothing
    (Python runs signal handlers there only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = {number: signal.getsignal(number) for number in HELD_SIGNALS}

    def hold(number, frame):
        received.append(number)

    for number in HELD_SIGNALS:
        signal.signal(number, hold)
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        for number in dict.fromkeys(received):
            handler = previous[number]
            if callable(handler):
                handler(number, None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(number)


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
        with deferred_signals():
            if path.exists():
                retired = _temporary_sibling(path, ".old")
                os.replace(path, retired)
                try:
                    os.replace(staging, path)
                except BaseException:
                    os.replace(retired, path)
                    raise
                shutil.rmtree(retired)
            else:
                os.replace(staging, path)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def owned_by(name: str, patterns) -> bool:
    """Whether an entry ``name`` of an output folder belongs to a command's set (``fnmatch`` patterns)."""
    return any(fnmatch.fnmatchcase(name, pattern) for pattern in patterns)


def foreign_entries(path: str | os.PathLike, patterns) -> tuple[list[str], list[str]]:
    """``(files, folders)``: the entries of the folder ``path`` that a command writing the set
    ``patterns`` did not write (none when it does not exist)."""
    path = Path(path)
    if not path.is_dir():
        return [], []
    files, folders = [], []
    for entry in sorted(path.iterdir(), key=lambda p: p.name):
        if owned_by(entry.name, patterns):
            continue
        (folders if entry.is_dir() and not entry.is_symlink() else files).append(entry.name)
    return files, folders


@contextmanager
def replace_output_set(path: str | os.PathLike, patterns):
    """Yield a staging folder for a command's output set in folder ``path``; on success ``path``
    holds the new set whole (`atomic_directory`).

    ``patterns`` (``fnmatch``) name every file and folder the command writes there: entries of an
    earlier run matching them are dropped (a re-run never mixes two runs' files), other files
    the folder holds are kept (carried over by hard links, or copies where links cannot be
    made). A folder holding other folders is refused: `check_output_folder` says so before the
    work starts.

    Raises:
        ValueError: when ``path`` is a file, or holds folders the command did not write.
    """
    path = Path(os.path.abspath(path))
    if path.exists() and not path.is_dir():
        raise ValueError(f"{path}: is a file; expected an output folder")
    if holds_working_directory(path):
        raise ValueError(f"{path}: {WORKING_DIRECTORY_REFUSED}")
    folders = foreign_entries(path, patterns)[1]
    if folders:
        raise ValueError(f"{path}: {foreign_folders_message(folders)}")
    with atomic_directory(path) as staging:
        yield staging
        for name in foreign_entries(path, patterns)[0]:
            if (staging / name).exists():
                continue
            try:
                os.link(path / name, staging / name, follow_symlinks=False)
            except OSError:
                shutil.copy2(path / name, staging / name, follow_symlinks=False)


def holds_working_directory(path: str | os.PathLike) -> bool:
    """Whether the folder ``path`` is the working directory or one above it (swapping it would
    strand the process and take everything below with it)."""
    path, cwd = Path(os.path.abspath(path)), Path.cwd()
    return path == cwd or path in cwd.parents


def foreign_folders_message(folders: list[str]) -> str:
    """The end of the message refusing an output folder that holds ``folders`` a command did not write."""
    shown = ", ".join(folders[:5]) + (f" and {len(folders) - 5} more" if len(folders) > 5 else "")
    return (f"holds folders this command did not write ({shown}); give an output folder of its own "
            "(new, empty, or an earlier output of the same command)")


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_path(path) as temporary:
        temporary.write_bytes(data)
    return Path(path)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def csv_text(columns, rows) -> str:
    """``rows`` (dicts keyed by ``columns``) as CSV text with a header line."""
    stream = io.StringIO()
    writer = csv.DictWriter(stream, list(columns), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return stream.getvalue()


def write_csv_atomic(path: str | os.PathLike, columns, rows) -> Path:
    """Write ``rows`` (dicts keyed by ``columns``) as CSV with a header to ``path`` atomically."""
    return write_text_atomic(path, csv_text(columns, rows))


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

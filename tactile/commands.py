"""Helpers every ``tars`` command shares: the command line and library versions it records,
where shipped data lives, where outputs go by default, the checks of an output path made before
the work starts, SIGTERM as an interruption, and command-line options made from a config
dataclass.

A frozen config dataclass is the single source of a setting's default and meaning:
`add_config_arguments` turns its fields into ``argparse`` options (defaults from the
fields, help from the ``Attributes:`` section of its docstring) and
`config_from_arguments` builds the config back from the parsed namespace, so a
hyper-parameter is written once.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import shlex
import signal
import sys
from pathlib import Path

SCALARS = (bool, int, float, str)
DEFAULT_OUTPUT_ROOT = Path("out")  # relative to the working directory: outputs never go into data/


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C's KeyboardInterrupt so the same clean-up runs (temporary files
    removed, an output folder left as it was)."""

    def __init__(self, number: int = signal.SIGTERM):
        super().__init__(signal.Signals(number).name)
        self.signal = number


def raise_terminated(number, frame) -> None:
    """A signal handler that turns SIGTERM into `Terminated`."""
    raise Terminated(number)


def default_output_dir(*parts: str) -> Path:
    """``out/<parts>`` under the working directory: where a command writes when not told (never
    the package's ``data/``)."""
    return DEFAULT_OUTPUT_ROOT.joinpath(*parts)


def _nearest_existing(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if os.path.lexists(candidate):
            return candidate
    return Path(".")


def _check_parent(path: Path, option: str) -> None:
    """The folders above ``path`` are folders (or can be made) and writable."""
    ancestor = _nearest_existing(path.parent if path.parent != path else path)
    if not ancestor.is_dir():
        raise ValueError(f"{option} {path}: cannot be created, {ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {path}: cannot be written, no write permission in {ancestor}")


def check_output_file(path, option: str = "--out") -> Path:
    """Refuse an output file path that cannot be written, before any work: an existing folder
    there, a file where a folder is needed above it, no permission. Returns the path."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{option} {path}: is a folder; expected the path of a file to write")
    _check_parent(path, option)  # an existing file is replaced by a rename: its folder must be writable
    return path


def check_output_folder(path, patterns, option: str = "--out") -> Path:
    """Refuse an output folder that cannot take a command's output set, before any work: an
    existing file there, a file above it, no permission, or other folders inside it
    (`tactile.files.replace_output_set` keeps other files, and replaces the set whole).
    Returns the path."""
    from tactile.files import (WORKING_DIRECTORY_REFUSED, foreign_entries, foreign_folders_message,
                               holds_working_directory)

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{option} {path}: is a file; expected an output folder")
    if holds_working_directory(path):
        raise ValueError(f"{option} {path}: {WORKING_DIRECTORY_REFUSED}")
    _check_parent(path, option)
    if path.is_dir():
        if not os.access(path, os.R_OK | os.X_OK):
            raise ValueError(f"{option} {path}: cannot be read, no permission")
        folders = foreign_entries(path, patterns)[1]
        if folders:
            raise ValueError(f"{option} {path}: {foreign_folders_message(folders)}")
    return path


TARS_MODULE = Path(__file__).resolve().parents[1] / "policy" / "cli.py"  # ``python -m policy.cli`` runs ``tars``


def command_line() -> str:
    """The command line of this process, as a user would type it (``tars ...``, also when it was
    started as ``python -m policy.cli``, so no machine path lands in a recorded command)."""
    if sys.argv and (sys.argv[0].endswith("tars") or Path(sys.argv[0]).resolve() == TARS_MODULE):
        return shlex.join(["tars", *sys.argv[1:]])
    return shlex.join(sys.argv)


RECORDED_LIBRARIES = ("mujoco", "torch", "numpy", "scipy", "gymnasium", "stable-baselines3")


def library_versions() -> dict[str, str | None]:
    """Python's and the installed versions of the libraries that shape a training run or an
    evaluation (None for one not installed): what a record carries so that two runs of one
    command can be told apart by their environment."""
    import platform
    from importlib import metadata

    versions = {"python": platform.python_version()}
    for name in RECORDED_LIBRARIES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def shipped_data_dir() -> Path:
    """``data/`` of the source tree: the shipped assets (checkpoints, calibrations, recordings)."""
    return Path(__file__).resolve().parents[1] / "data"


def default_checkpoint_dir() -> Path:
    """``data/gelsight`` of the source tree: the shipped checkpoint and adjustment (read by
    default; nothing writes there unless given it explicitly with ``--out``)."""
    return shipped_data_dir() / "gelsight"


def attribute_help(config_class) -> dict[str, str]:
    """Field name -> its description in the ``Attributes:`` section of the class docstring.

    A description runs from ``name:`` to the next field's ``name:`` (several fields may share
    a line, as in ``stiffness: E * t, N/m. poisson: dimensionless.``).
    """
    doc = config_class.__doc__ or ""
    if "Attributes:" not in doc:
        return {}
    text = " ".join(doc.split("Attributes:", 1)[1].split())
    names = [f.name for f in dataclasses.fields(config_class)]
    starts = sorted((match.start(), match.end(), name) for name in names
                    for match in [re.search(rf"(?<![\w`]){re.escape(name)}:\s", text)] if match)
    described = {}
    for k, (_, end, name) in enumerate(starts):
        stop = starts[k + 1][0] if k + 1 < len(starts) else len(text)
        described[name] = text[end:stop].strip()
    return described


def _option(name: str, prefix: str) -> str:
    return "--" + prefix + name.replace("_", "-")


def _destination(name: str, prefix: str) -> str:
    return (prefix + name).replace("-", "_")


def configurable_fields(config_class, exclude=()) -> list:
    """The fields of ``config_class`` that can be command-line options: scalars and tuples of
    scalars (nested configs and others are left to the caller), less ``exclude``."""
    chosen = []
    for item in dataclasses.fields(config_class):
        if item.name in exclude or not item.init:
            continue
        default = _default(item)
        if default is dataclasses.MISSING or isinstance(default, SCALARS) or (
                isinstance(default, tuple) and default and all(isinstance(v, SCALARS) for v in default)):
            chosen.append(item)
    return chosen


def _default(item):
    if item.default is not dataclasses.MISSING:
        return item.default
    if item.default_factory is not dataclasses.MISSING:
        return item.default_factory()
    return dataclasses.MISSING


def add_config_arguments(parser: argparse.ArgumentParser, config_class, exclude=(), prefix: str = "",
                         types: dict | None = None) -> None:
    """Add one option per configurable field of ``config_class`` to ``parser``.

    Args:
        parser: the parser (or argument group) to extend.
        config_class: a dataclass; its defaults are the options' defaults, a field without a
            default becomes a required option.
        exclude: field names to leave out (the command sets them itself).
        prefix: put before each option name (e.g. ``"flow-"`` gives ``--flow-scale``).
        types: field name -> argparse ``type`` for fields without a default (default ``int``).
    Booleans become ``--name/--no-name``; tuples take one or more values of their elements'
    type; a field's ``metadata["choices"]`` becomes the option's choices.
    """
    described = attribute_help(config_class)
    for item in configurable_fields(config_class, exclude):
        default = _default(item)
        options = {"dest": _destination(item.name, prefix), "help": described.get(item.name, "")}
        if "choices" in item.metadata:
            options["choices"] = tuple(item.metadata["choices"])
        if default is dataclasses.MISSING:
            options.update(required=True, type=(types or {}).get(item.name, int))
        elif isinstance(default, bool):
            options.update(action=argparse.BooleanOptionalAction, default=default)
        elif isinstance(default, tuple):
            options.update(nargs="+", type=type(default[0]), default=default)
        else:
            options.update(type=type(default), default=default)
        if default is not dataclasses.MISSING:
            shown = " ".join(map(str, default)) if isinstance(default, tuple) else default
            options["help"] = f"{options['help']} (default: {shown})".strip()
        parser.add_argument(_option(item.name, prefix), **options)


def config_from_arguments(config_class, args: argparse.Namespace, prefix: str = "", **fixed):
    """Build ``config_class`` from the options `add_config_arguments` added (same ``prefix``).

    ``fixed`` gives the fields the command sets itself, and must name every field it excluded:
    a namespace attribute of a field's name is otherwise taken as that field's value."""
    values = {}
    for item in dataclasses.fields(config_class):
        destination = _destination(item.name, prefix)
        if item.name in fixed or not hasattr(args, destination):
            continue
        value = getattr(args, destination)
        values[item.name] = tuple(value) if isinstance(value, list) else value
    return config_class(**values, **fixed)

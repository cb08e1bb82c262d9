"""Helpers every ``tars`` command shares: the command line it records, where shipped data
lives, and command-line options made from a config dataclass.

A frozen config dataclass is the single source of a setting's default and meaning:
`add_config_arguments` turns its fields into ``argparse`` options (defaults from the
fields, help from the ``Attributes:`` section of its docstring) and
`config_from_arguments` builds the config back from the parsed namespace, so a
hyper-parameter is written once.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import shlex
import sys
from pathlib import Path

SCALARS = (bool, int, float, str)


def command_line() -> str:
    """The command line of this process, as a user would type it (``tars ...``)."""
    return shlex.join(["tars", *sys.argv[1:]]) if sys.argv and sys.argv[0].endswith("tars") else shlex.join(sys.argv)


def shipped_data_dir() -> Path:
    """``data/`` of the source tree: the shipped assets (checkpoints, calibrations, recordings)."""
    return Path(__file__).resolve().parents[1] / "data"


def default_checkpoint_dir() -> Path:
    """``data/gelsight`` of the source tree: the shipped checkpoint and adjustment."""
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

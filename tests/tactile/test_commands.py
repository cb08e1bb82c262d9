"""Config dataclasses as the single source of command-line defaults, and progress bars in logs."""

import argparse
import dataclasses
import io

import pytest

from tactile.commands import add_config_arguments, attribute_help, config_from_arguments


@dataclasses.dataclass(frozen=True)
class Example:
    """A config to turn into options.

    Attributes:
        steps: how many steps. rate: learning rate,
            1/s (a description over two lines).
        name: what to call it.
        flag: whether to do it.
        sizes: layer widths.
        nested: not a command-line option.
        kind: one of two kinds.
    """

    steps: int
    rate: float = 0.5
    name: str = "x"
    flag: bool = True
    sizes: tuple = (64, 32)
    nested: dict = dataclasses.field(default_factory=dict)
    kind: str = dataclasses.field(default="a", metadata={"choices": ("a", "b")})


def parser_for(config_class, **options):
    parser = argparse.ArgumentParser()
    add_config_arguments(parser, config_class, **options)
    return parser


def test_defaults_and_help_come_from_the_dataclass():
    parser = parser_for(Example)
    config = config_from_arguments(Example, parser.parse_args(["--steps", "3"]))
    assert config == Example(steps=3)
    text = parser.format_help()
    assert "learning rate, 1/s (a description over two lines). (default: 0.5)" in " ".join(text.split())
    assert "--nested" not in text
    assert attribute_help(Example)["steps"] == "how many steps."
    with pytest.raises(SystemExit):
        parser.parse_args([])  # steps has no default: required
    with pytest.raises(SystemExit):
        parser.parse_args(["--steps", "1", "--kind", "c"])  # choices from the field's metadata


def test_options_override_each_field_type():
    parser = parser_for(Example, prefix="ex-")
    args = parser.parse_args(["--ex-steps", "7", "--ex-rate", "0.1", "--ex-name", "y", "--no-ex-flag",
                              "--ex-sizes", "8", "4", "2", "--ex-kind", "b"])
    config = config_from_arguments(Example, args, prefix="ex-", nested={"k": 1})
    assert config == Example(steps=7, rate=0.1, name="y", flag=False, sizes=(8, 4, 2), nested={"k": 1}, kind="b")
    assert isinstance(config.sizes, tuple) and isinstance(config.sizes[0], int)


def test_excluded_fields_are_set_by_the_command():
    parser = parser_for(Example, exclude=("rate",))
    assert "--rate" not in parser.format_help()
    config = config_from_arguments(Example, parser.parse_args(["--steps", "1"]), rate=2.0)
    assert config.rate == 2.0


@pytest.mark.parametrize("module, add, config_path, argv", [
    ("calibration.gelsight_commands", "add_train_arguments", "tactile.gelsight.training.TrainConfig",
     ["--data", "d"]),
    ("tactile.gelsight.commands", "add_simulate_arguments", "tactile.gelsight.dataset.DatasetConfig",
     ["--samples", "5", "--seed", "1", "--out", "o"]),
    ("calibration.commands", "add_calibrate_arguments", "calibration.bubble.CalibrationConfig",
     ["rec", "--sensor", "s.json", "--out", "c.json"]),
])
def test_the_commands_defaults_are_the_configs(module, add, config_path, argv):
    """Each command's parsed defaults rebuild the dataclass's own defaults (nothing restated)."""
    import importlib

    parser = argparse.ArgumentParser()
    getattr(importlib.import_module(module), add)(parser)
    module_name, class_name = config_path.rsplit(".", 1)
    config_class = getattr(importlib.import_module(module_name), class_name)
    args = parser.parse_args(argv)
    given = {"samples": 5, "seed": 1} if class_name == "DatasetConfig" else {}
    fixed = {"reference_frames": (0,)} if class_name == "CalibrationConfig" else {}  # the command's own option
    assert config_from_arguments(config_class, args, **fixed) == config_class(**given, **fixed)


def test_a_log_gets_a_few_plain_lines_per_bar():
    from tactile.progress import progress_bar

    stream = io.StringIO()
    for _ in progress_bar(range(1000), file=stream, desc="work"):
        pass
    with progress_bar(total=40, file=stream, desc="manual") as bar:
        for _ in range(40):
            bar.update(1)
    text = stream.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert 2 <= sum(line.startswith("work") for line in lines) <= 5
    assert 2 <= sum(line.startswith("manual") for line in lines) <= 5
    assert lines[-1].startswith("manual: 100%") and all(line.strip() for line in lines)


def test_a_terminal_gets_tqdms_own_bar():
    from tqdm import tqdm

    from tactile.progress import LogProgress, progress_bar

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    bar = progress_bar(range(3), file=Terminal())
    assert type(bar) is tqdm and not isinstance(bar, LogProgress)
    bar.close()

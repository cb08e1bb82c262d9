"""The `tars simulate|train|evaluate gelsight` commands end to end, at toy sizes."""

import argparse
import json

import pytest

from calibration import gelsight_commands
from tactile.gelsight import commands


def parse(add, argv):
    parser = argparse.ArgumentParser()
    add(parser)
    return parser.parse_args([str(a) for a in argv])


def test_simulate_train_evaluate(tmp_path, capsys):
    data, held_out, model = tmp_path / "data", tmp_path / "held", tmp_path / "model"
    commands.run_simulate(parse(commands.add_simulate_arguments, ["--samples", 14, "--seed", 3, "--out", data]))
    commands.run_simulate(parse(commands.add_simulate_arguments,
                                ["--samples", 4, "--seed", 4, "--indenters", "held-out", "--out", held_out]))
    gelsight_commands.run_train(parse(gelsight_commands.add_train_arguments,
                             ["--data", data, "--out", model, "--epochs", 1, "--threads", 1]))
    for name in ("wrench_cnn.pt", "adjustment.json", "training_curve.png"):
        assert (model / name).is_file()
    commands.run_evaluate(parse(commands.add_evaluate_arguments,
                                ["--data", held_out, "--checkpoint", model / "wrench_cnn.pt",
                                 "--adjustment", model / "adjustment.json"]))
    stored = json.loads((held_out / "metrics.json").read_text())
    assert stored["indenters"] == "held-out" and stored["samples"] == 4
    for axis in ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz"):
        assert set(stored["cnn"][axis]) >= {"rmse", "mae", "range"}
        assert stored["cnn"][axis]["rmse"] >= stored["cnn"][axis]["mae"] >= 0
    assert 0 <= stored["iou"] <= 1
    out = capsys.readouterr().out
    assert "wrote 14 presses" in out and "contact IoU" in out and "Fz" in out


def test_train_rejects_a_tiny_limit(tmp_path):
    commands.run_simulate(parse(commands.add_simulate_arguments, ["--samples", 2, "--seed", 0, "--out", tmp_path / "d"]))
    with pytest.raises(ValueError, match="limit"):
        gelsight_commands.run_train(parse(gelsight_commands.add_train_arguments, ["--data", tmp_path / "d", "--limit", 3]))


def test_simulate_records_the_gel_model(tmp_path):
    # The datasets default to the taxel gel; `--gel box` gives the single gel box.
    for gel, argv in (("taxels", []), ("box", ["--gel", "box"])):
        out = tmp_path / gel
        commands.run_simulate(parse(commands.add_simulate_arguments, ["--samples", 2, "--seed", 0, "--out", out, *argv]))
        assert json.loads((out / "meta.json").read_text())["pad"]["gel_model"] == gel

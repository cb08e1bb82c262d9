"""The `tars simulate|train|evaluate gelsight` commands end to end, at toy sizes."""

import argparse
import json

import numpy as np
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


def test_train_on_several_datasets(tmp_path, capsys):
    # Two seeds are trained on together, in order; datasets of different pads are refused.
    from tactile.gelsight import dataset

    for seed in (5, 6):
        commands.run_simulate(parse(commands.add_simulate_arguments,
                                    ["--samples", 5, "--seed", seed, "--out", tmp_path / f"s{seed}"]))
    parts = [dataset.load(tmp_path / f"s{seed}") for seed in (5, 6)]
    joined = dataset.concatenate(parts)
    assert len(joined) == 10 and joined.meta["samples"] == 10
    assert (joined.wrenches[5:] == parts[1].wrenches).all() and joined.families[:5] == parts[0].families
    gelsight_commands.run_train(parse(gelsight_commands.add_train_arguments,
                                      ["--data", tmp_path / "s5", tmp_path / "s6", "--out", tmp_path / "m",
                                       "--epochs", 1, "--threads", 1]))
    assert "on 10 samples" in capsys.readouterr().out
    commands.run_simulate(parse(commands.add_simulate_arguments,
                                ["--samples", 2, "--seed", 7, "--gel", "box", "--out", tmp_path / "box"]))
    with pytest.raises(ValueError, match="different pad"):
        dataset.concatenate([parts[0], dataset.load(tmp_path / "box")])


def test_simulate_draws_the_normal_force_it_is_given(tmp_path):
    # `--load-normal MIN MAX` sets the presses' normal force (the wrench CNN's training range);
    # the default range is the one the shipped datasets were made with, press for press.
    from tactile.gelsight import dataset

    for name, argv in (("default", []), ("explicit", ["--load-normal", 0.3, 6.0]), ("wide", ["--load-normal", 10, 12])):
        commands.run_simulate(parse(commands.add_simulate_arguments,
                                    ["--samples", 4, "--seed", 1, "--out", tmp_path / name, *argv]))
    default, explicit, wide = (dataset.load(tmp_path / name) for name in ("default", "explicit", "wide"))
    assert (default.wrenches == explicit.wrenches).all() and (default.images == explicit.images).all()
    assert wide.meta["config"]["loads"]["normal"] == [10.0, 12.0]
    pressed = -wide.wrenches[:, 2]
    assert (pressed > 0.5).sum() >= 3  # an indenter may miss the gel
    assert np.all((pressed[pressed > 0.5] > 9.0) & (pressed[pressed > 0.5] < 13.0)), pressed
    assert pressed.max() > 2 * (-default.wrenches[:, 2]).max()


@pytest.mark.parametrize("argv, message", [(["--load-normal", 5, 1], "normal"), (["--load-normal", 0, 3], "normal"),
                                           (["--load-normal", 2], "normal"),
                                           (["--load-position-fraction", 1.5], "position_fraction")])
def test_simulate_refuses_bad_loads_before_writing(tmp_path, argv, message):
    with pytest.raises(ValueError, match=message):
        commands.run_simulate(parse(commands.add_simulate_arguments,
                                    ["--samples", 2, "--seed", 0, "--out", tmp_path / "d", *argv]))
    assert not (tmp_path / "d").exists()

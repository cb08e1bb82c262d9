"""The ``tars`` command line: help lists the commands, the demo runs and recovers the force."""

import argparse
import subprocess
import sys

import numpy as np

from policy.cli import build_parser
from calibration.demo import run_gelsight, run_model_check


def test_help_lists_every_command():
    result = subprocess.run([sys.executable, "-m", "policy.cli", "--help"], capture_output=True, text=True,
                            check=True)
    for command in ("demo", "simulate", "calibrate", "estimate", "train", "evaluate", "render"):
        assert command in result.stdout


def test_model_check_recovers_the_net_force(tmp_path):
    forces = run_model_check(tmp_path, np.random.default_rng(0))
    # The group-sparse estimate from noisy displacements is within 10% of the true net force.
    assert np.linalg.norm(forces["sparse"] - forces["true"]) < 0.1 * np.linalg.norm(forces["true"])
    assert (tmp_path / "model_check_pressure.png").stat().st_size > 10_000


def test_gelsight_demo_reads_fresh_presses_within_the_held_out_targets(tmp_path):
    # 40 presses of the held-out family with a seed no dataset uses; measured Fx 3.5%, Fy
    # 4.9%, Fz 6.9%, torques 3.1-3.9% of each label's range (held-out targets 10% / 20%).
    errors = run_gelsight(tmp_path)
    for axis, bound in (("Fx", 0.10), ("Fy", 0.10), ("Fz", 0.10), ("Tx", 0.20), ("Ty", 0.20), ("Tz", 0.20)):
        assert errors[axis]["rmse_fraction"] < bound, (axis, errors[axis])
    assert (tmp_path / "gelsight_press.png").stat().st_size > 10_000


def test_unknown_command_is_refused():
    parser = build_parser()
    try:
        parser.parse_args(["fly"])
    except SystemExit as exit_:
        assert exit_.code == 2
    else:
        raise AssertionError("an unknown command was accepted")


def test_no_option_shadows_the_command_words():
    # "command" and "target" hold the command's words ("train", "student"): an option of that
    # name would overwrite them after parsing (a --target once broke `tars train consistency`).
    from policy.cli import COMMANDS

    parser = build_parser()
    for words, *_ in COMMANDS:
        subparsers = parser
        for word in words:
            choices = next(a for a in subparsers._actions if isinstance(a, argparse._SubParsersAction)).choices
            subparsers = choices[word]
        shadowing = [a.option_strings for a in subparsers._actions if a.dest in ("command", "target")]
        assert not shadowing, (words, shadowing)

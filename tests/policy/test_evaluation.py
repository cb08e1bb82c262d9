"""Evaluating a policy: the interval, the files `tars evaluate policy` writes, and Ray giving the
same episodes as a local run."""

import csv
import json

import numpy as np
import pytest

pytest.importorskip("mujoco")

from policy.cli import main  # noqa: E402
from policy.evaluation import wilson_interval  # noqa: E402
from policy.rollout import PolicySpec, collect, load_episodes, save_episodes  # noqa: E402


def test_wilson_interval_matches_the_closed_form():
    low, high = wilson_interval(8, 10)
    assert low == pytest.approx(0.4902, abs=1e-4) and high == pytest.approx(0.9433, abs=1e-4)
    low, high = wilson_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(0.2775, abs=1e-4)
    assert wilson_interval(100, 100)[1] == 1.0


def test_evaluate_policy_writes_the_summary_rows_table_and_plot(tmp_path, capsys):
    assert main(["evaluate", "policy", "--task", "Lift", "--policy", "scripted", "--episodes", "3", "--seed", "5",
                 "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "evaluation.json").read_text())
    for key in ("task", "policy", "episodes", "successes", "success_rate", "mean_return", "mean_length", "seed"):
        assert key in summary
    assert summary["task"] == "Lift" and summary["episodes"] == 3 and summary["seed"] == 5
    rows = list(csv.DictReader((tmp_path / "episodes.csv").open()))
    assert [int(r["seed"]) for r in rows] == [5, 6, 7]
    assert summary["successes"] == sum(int(r["success"]) for r in rows) == 3  # the scripted controller solves Lift
    assert summary["mean_length"] == pytest.approx(np.mean([int(r["length"]) for r in rows]))
    assert "| Lift | scripted | 3 | 3/3" in (tmp_path / "evaluation.md").read_text()
    assert (tmp_path / "evaluation.png").stat().st_size > 5_000
    assert "3/3 (100%)" in capsys.readouterr().out


def test_evaluation_refuses_training_seeds(tmp_path, capsys):
    assert main(["evaluate", "policy", "--task", "Lift", "--policy", "scripted", "--episodes", "10",
                 "--seed", "9999995", "--out", str(tmp_path)]) == 2
    assert "training uses the seeds above" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_another_object_changes_the_episode_and_a_wrong_one_is_named(tmp_path, capsys):
    bulb, = collect("Lift", PolicySpec("scripted"), [3])
    apple, = collect("Lift", PolicySpec("scripted", object_name="apple"), [3])
    assert not np.allclose(bulb.states[0], apple.states[0])  # another shape rests at another height
    assert main(["evaluate", "policy", "--task", "Lift", "--policy", "scripted", "--episodes", "1", "--object",
                 "teapot", "--out", str(tmp_path)]) == 2
    assert "object_name: expected one of" in capsys.readouterr().err
    assert main(["evaluate", "policy", "--task", "OpenDoor", "--policy", "scripted", "--episodes", "1", "--object",
                 "apple", "--out", str(tmp_path)]) == 2
    assert "only Lift and PickPlace" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_episodes_round_trip_through_a_dataset(tmp_path):
    episodes = collect("PullDrawer", PolicySpec("scripted"), [3, 4], progress=False)
    save_episodes(tmp_path / "set", episodes, command="test")
    loaded = load_episodes(tmp_path / "set")
    assert [e.seed for e in loaded] == [3, 4]
    for a, b in zip(episodes, loaded):
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.actions, b.actions)
        assert a.success == b.success and a.discounted_return(0.99) == b.discounted_return(0.99)


def test_ray_collects_the_same_episodes_as_a_local_run():
    ray = pytest.importorskip("ray")
    seeds = [11, 12, 13]
    local = collect("Lift", PolicySpec("scripted"), seeds, progress=False)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        remote = collect("Lift", PolicySpec("scripted"), seeds, ray_address="local", progress=False)
    finally:
        ray.shutdown()
    assert [e.seed for e in remote] == seeds
    for a, b in zip(local, remote):
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.actions, b.actions)

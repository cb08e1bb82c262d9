"""Averaging students' weights (`policy.learn.averaging`) at a tiny scale: the average is each
weight's weighted mean, the folder reloads to its reference, equal students average to
themselves, and what cannot be averaged is refused."""

import json
import shutil

import numpy as np
import pytest

pytest.importorskip("mujoco")

import torch  # noqa: E402

from policy.learn.averaging import average_students  # noqa: E402
from policy.learn.dagger import StudentConfig, train_student  # noqa: E402
from policy.student.student import StudentPolicy  # noqa: E402

TINY_STUDENT = dict(points=160, buffer_size=200, batch_size=8, learning_starts=20, eval_episodes=1, components=2,
                    threads=1, steps=40, eval_every=40, beta_decay_steps=1_000_000)


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """A tiny student and a copy whose encoder and MLP weights were moved (a stand-in for a fine-tune)."""
    first = tmp_path_factory.mktemp("first")
    train_student("Lift", StudentConfig(hidden=(16,), **TINY_STUDENT), first, "scripted", progress=False)
    second = tmp_path_factory.mktemp("second") / "student"
    shutil.copytree(first, second)
    weights = torch.load(second / "student.pt", weights_only=True)
    generator = torch.Generator().manual_seed(0)
    for key, value in weights.items():
        if value.is_floating_point() and not key.startswith("proprio_"):
            weights[key] = value + 0.01 * torch.randn(value.shape, generator=generator)
    torch.save(weights, second / "student.pt")
    return first, second


def test_the_average_is_each_weights_weighted_mean_and_reloads(pair, tmp_path):
    first, second = pair
    record = average_students([first, second], tmp_path / "soup", weights=[3, 1], command="tars train average (test)")
    assert record["shares"] == [0.75, 0.25]
    a, b = (torch.load(path / "student.pt", weights_only=True) for path in (first, second))
    soup = torch.load(tmp_path / "soup" / "student.pt", weights_only=True)
    moved = 0
    for key in a:
        torch.testing.assert_close(soup[key], (0.75 * a[key].double() + 0.25 * b[key].double()).to(a[key].dtype))
        moved += not torch.equal(soup[key], a[key])
    assert moved > 0
    reference = json.loads((tmp_path / "soup" / "reference.json").read_text())
    inputs = {key: np.asarray(value, dtype=np.float32) for key, value in reference["inputs"].items()}
    inputs["mask"] = inputs["mask"].astype(bool)
    np.testing.assert_allclose(StudentPolicy(tmp_path / "soup").act(inputs), reference["action"], atol=1e-5)
    info = json.loads((tmp_path / "soup" / "config.json").read_text())
    assert info["average"] == record and info["command"] == "tars train average (test)"
    assert info["earlier_stages"][-1]["command"] == json.loads((first / "config.json").read_text())["command"]


def test_a_student_averaged_with_itself_is_itself(pair, tmp_path):
    first, _ = pair
    average_students([first, first], tmp_path / "same")
    a, soup = (torch.load(path / "student.pt", weights_only=True) for path in (first, tmp_path / "same"))
    assert all(torch.equal(a[key], soup[key]) for key in a)


def test_it_refuses_what_it_cannot_average(pair, tmp_path):
    first, second = pair
    with pytest.raises(ValueError, match="students: expected at least two"):
        average_students([first], tmp_path / "a")
    with pytest.raises(ValueError, match="weights: expected 2 positive numbers"):
        average_students([first, second], tmp_path / "b", weights=[1, 0])
    with pytest.raises(ValueError, match="weights: expected 2 positive numbers"):
        average_students([first, second], tmp_path / "c", weights=[1])
    with pytest.raises(ValueError, match="students: expected a student folder"):
        average_students([first, tmp_path], tmp_path / "d")
    other = tmp_path / "other"
    train_student("Lift", StudentConfig(hidden=(8,), **TINY_STUDENT), other, "scripted", progress=False)
    with pytest.raises(ValueError, match="differs from the first student"):
        average_students([first, other], tmp_path / "e")
    average_students([first, second], tmp_path / "f")
    with pytest.raises(ValueError, match="already holds a student"):
        average_students([first, second], tmp_path / "f")


def test_a_stage_started_from_an_average_keeps_the_average_among_its_earlier_stages(pair, tmp_path):
    """`policy.student.student.fold_stage`, which the average and `tars train consistency` share: the
    folder a stage starts from moves into ``earlier_stages``, its ``average`` record with it."""
    first, second = pair
    record = average_students([first, second], tmp_path / "soup")
    again = average_students([tmp_path / "soup", first], tmp_path / "again", weights=[1, 3])
    info = json.loads((tmp_path / "again" / "config.json").read_text())
    assert info["average"] == again
    assert info["earlier_stages"][-1]["average"] == record
    assert "average" not in info["earlier_stages"][-2]
    assert len(info["earlier_stages"]) == len(json.loads((first / "config.json").read_text()).get("earlier_stages", [])) + 2

"""The shipped students and affordance networks: each loads, reproduces its stored reference
output, and a student solves most of a few fixed-seed episodes of its task in full mode."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip("mujoco")

from policy.envs import TASKS  # noqa: E402
from policy.rollout import PolicySpec, collect  # noqa: E402
from policy.student.affordance import AffordanceModel  # noqa: E402
from policy.student.student import StudentPolicy  # noqa: E402

POLICIES = Path(__file__).resolve().parents[2] / "data" / "policies"


def shipped(task: str, name: str, marker: str) -> Path:
    directory = POLICIES / task / name
    if not (directory / marker).is_file():
        pytest.skip(f"no shipped {task} {name} yet ({directory} has no {marker})")
    return directory


def vta_dirs():
    return sorted(str(p.parent.relative_to(POLICIES)) for p in POLICIES.glob("*/vta-*/vta.pt"))


def extra_student_dirs():
    return sorted(str(p.parent.relative_to(POLICIES)) for p in POLICIES.glob("*/student-*/student.pt"))


@pytest.mark.parametrize("relative", [f"{task}/student" for task in sorted(TASKS)] + extra_student_dirs())
def test_shipped_student_gives_its_reference_action(relative):
    task, name = relative.split("/")
    directory = shipped(task, name, "student.pt")
    reference = json.loads((directory / "reference.json").read_text())
    student = StudentPolicy(directory)
    inputs = {key: np.asarray(value, dtype=np.float32) for key, value in reference["inputs"].items()}
    inputs["mask"] = inputs["mask"].astype(bool)
    np.testing.assert_allclose(student.act(inputs), reference["action"], atol=1e-5)
    config = json.loads((directory / "config.json").read_text())
    assert config["task"] == task and config["command"].startswith(("tars train student", "tars train consistency"))
    if config["command"].startswith("tars train consistency"):  # a fine-tune: DAgger trained it first
        assert config["earlier_stages"][0]["command"].startswith("tars train student")
    for name in ("training.csv", "learning_curve.png", "evaluation.json"):
        assert (directory / name).is_file(), name


# Fewest successes of 10 fixed-seed episodes (seeds 100-109). PickPlace's student is near its
# target (82/100 on seeds 0-99, 77/100 on seeds 200-299; 7 of these 10, its DAgger student's 5):
# at a 50% rate, 2 or more come up 99% of the time, and a broken student gets none.
MIN_SUCCESSES = {"PickPlace": 2}


@pytest.mark.parametrize("relative", [f"{task}/student" for task in sorted(TASKS)] + extra_student_dirs())
def test_shipped_student_solves_its_task(relative):
    task, name = relative.split("/")
    directory = shipped(task, name, "student.pt")
    episodes = collect(task, PolicySpec(str(directory)), range(100, 110), progress=False)
    assert sum(e.success for e in episodes) >= MIN_SUCCESSES.get(task, 7), [e.seed for e in episodes if not e.success]


@pytest.mark.parametrize("relative", vta_dirs() or ["none"])
def test_shipped_vta_gives_its_reference_affordance(relative):
    if relative == "none":
        pytest.skip("no shipped VTA yet")
    directory = POLICIES / relative
    reference = json.loads((directory / "reference.json").read_text())
    model = AffordanceModel.load(directory)
    mask = torch.tensor(reference["mask"], dtype=torch.bool)[None]
    with torch.no_grad():
        logits = model.logits(torch.tensor(reference["points"], dtype=torch.float32)[None],
                              torch.tensor(reference["one_hot"], dtype=torch.float32)[None], mask)
    affordance = (torch.sigmoid(logits) * mask)[0].numpy()
    np.testing.assert_allclose(affordance, reference["affordance"], atol=1e-5)
    assert json.loads((directory / "config.json").read_text())["command"].startswith("tars train vta")

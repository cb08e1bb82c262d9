"""The consistency stage at a tiny scale: it trains the encoder alone towards the full cloud's
codes, lowers the sparse cloud's code error, writes a student folder that reloads to its
reference, resumes an interrupted run to the same weights, and refuses what it cannot use."""

import json
import time

import numpy as np
import pytest

pytest.importorskip("mujoco")

import torch  # noqa: E402

from policy.learn import consistency  # noqa: E402
from policy.learn.consistency import ConsistencyConfig, train_consistency  # noqa: E402
from policy.learn.dagger import StudentConfig, train_student  # noqa: E402
from policy.student.student import StudentPolicy  # noqa: E402

TINY_STUDENT = dict(points=160, buffer_size=200, batch_size=8, learning_starts=20, eval_episodes=1, components=2,
                    threads=1, steps=60, eval_every=60, beta_decay_steps=1_000_000)
TINY = ConsistencyConfig(samples=90, updates=40, batch_size=8, learning_rate=1e-3, checkpoint_every=20, seed=3)


@pytest.fixture(scope="module")
def init(tmp_path_factory):
    out = tmp_path_factory.mktemp("init")
    train_student("Lift", StudentConfig(hidden=(16,), **TINY_STUDENT), out, "scripted", progress=False)
    return out


@pytest.fixture(scope="module")
def run(init, tmp_path_factory):
    out = tmp_path_factory.mktemp("consistency") / "student"
    start = time.perf_counter()
    state = train_consistency(init, out, TINY, command="tars train consistency (test)", progress=False)
    return out, {**state, "elapsed_s": time.perf_counter() - start}


def test_only_the_encoder_trains_and_the_sparse_code_error_falls(init, run):
    out, state = run
    before = torch.load(init / "student.pt", weights_only=True)
    after = torch.load(out / "student.pt", weights_only=True)
    changed = {key for key in before if not torch.equal(before[key], after[key])}
    assert changed and all(key.startswith("encoder.") for key in changed)
    assert any(not key.startswith("encoder.") for key in before)  # the MLP and heads: there, unchanged
    first, last = state["log"][0], state["log"][-1]
    assert first["updates"] == 0 and last["updates"] == TINY.updates
    assert first["sparse_code_error"] > 0 and first["full_code_error"] == 0  # init is its own target
    assert last["sparse_code_error"] < 0.8 * first["sparse_code_error"]
    assert 0 < first["wall_s"] < last["wall_s"] <= state["elapsed_s"]  # each second counted once


def test_the_folder_is_a_student_that_reloads_to_its_reference(init, run):
    out, _ = run
    reference = json.loads((out / "reference.json").read_text())
    inputs = {key: np.asarray(value, dtype=np.float32) for key, value in reference["inputs"].items()}
    inputs["mask"] = inputs["mask"].astype(bool)
    np.testing.assert_allclose(StudentPolicy(out).act(inputs), reference["action"], atol=1e-5)
    info = json.loads((out / "config.json").read_text())
    assert info["command"] == "tars train consistency (test)" and info["aggregate"] == []
    assert info["earlier_stages"][-1]["command"] == json.loads((init / "config.json").read_text())["command"]
    assert info["consistency"]["config"] == {**TINY.__dict__}
    assert (out / "training.csv").read_text().count("\n") == 1 + 1 + TINY.updates // TINY.checkpoint_every
    assert (out / "learning_curve.png").stat().st_size > 0


def test_an_interrupted_run_resumes_to_the_same_weights(init, run, tmp_path, monkeypatch):
    out = tmp_path / "interrupted"
    save = consistency._save_checkpoint
    calls = []

    def save_then_stop(*args):
        save(*args)
        calls.append(1)
        if len(calls) == 2:  # during collection: 20+ steps in, at an episode's end
            raise KeyboardInterrupt

    monkeypatch.setattr(consistency, "_save_checkpoint", save_then_stop)
    with pytest.raises(KeyboardInterrupt):
        train_consistency(init, out, TINY, progress=False)
    monkeypatch.setattr(consistency, "_save_checkpoint", save)
    state = train_consistency(init, out, TINY, resume=True, command="resumed", progress=False)
    assert state["resumed_with"] == ["resumed"] and state["steps"] == TINY.samples
    expected = torch.load(run[0] / "student.pt", weights_only=True)
    resumed = torch.load(out / "student.pt", weights_only=True)
    assert all(torch.equal(expected[key], resumed[key]) for key in expected)


def test_it_refuses_what_it_cannot_use(init, run, tmp_path):
    out, _ = run
    with pytest.raises(ValueError, match="already holds a student run"):
        train_consistency(init, out, TINY, progress=False)
    with pytest.raises(ValueError, match=r"settings \['learning_rate'\] differ"):
        train_consistency(init, out, ConsistencyConfig(**{**TINY.__dict__, "learning_rate": 1e-2}), resume=True,
                          progress=False)
    with pytest.raises(ValueError, match=r"whose \['init_weights', 'target_weights'\] are not"):
        train_consistency(other_init(init, tmp_path), out, TINY, resume=True, progress=False)
    with pytest.raises(ValueError, match="init: expected a student folder"):
        train_consistency(tmp_path, tmp_path / "x", TINY, progress=False)
    other = tmp_path / "wider"
    train_student("Lift", StudentConfig(hidden=(24,), **TINY_STUDENT), other, "scripted", progress=False)
    with pytest.raises(ValueError, match=r"target: .* differs from init .* \['network'\]"):
        train_consistency(init, tmp_path / "y", TINY, target=other, progress=False)


def other_init(init, tmp_path):
    """A copy of the student folder ``init`` with one encoder weight changed."""
    import shutil

    copy = tmp_path / "changed"
    shutil.copytree(init, copy)
    weights = torch.load(copy / "student.pt", weights_only=True)
    key = next(k for k in weights if k.startswith("encoder."))
    weights[key] = weights[key] + 1e-3
    torch.save(weights, copy / "student.pt")
    return copy


def test_a_trunk_metric_run_lowers_its_sparse_error(init, tmp_path):
    """The same tiny run measured through the trunk's first layer (`ConsistencyConfig.metric`)."""
    import dataclasses

    state = train_consistency(init, tmp_path / "student", dataclasses.replace(TINY, metric="trunk"), progress=False)
    first, last = state["log"][0], state["log"][-1]
    assert first["full_code_error"] == 0 and last["sparse_code_error"] < 0.8 * first["sparse_code_error"]
    info = json.loads((tmp_path / "student" / "config.json").read_text())
    assert info["consistency"]["config"]["metric"] == "trunk"


@pytest.mark.parametrize("auxiliary", [0, 6])
def test_the_trunk_view_is_what_the_first_layer_sees_of_a_code(auxiliary):
    """``metric="trunk"``: two codes' views differ by what they change in the trunk's first linear
    layer, whatever the proprioception, the auxiliary head's estimate included where the trunk
    reads it (`consistency.code_view`); "code" is the identity."""
    from policy.networks.vtp import VTPConfig, VTPNetwork

    torch.manual_seed(0)
    network = VTPNetwork(VTPConfig(proprio_dim=5, action_dim=3, latent=12, hidden=(20,), components=2,
                                   auxiliary_outputs=auxiliary, auxiliary_input=bool(auxiliary)))
    view = consistency.code_view(network, "trunk")
    codes, proprio = torch.randn(2, 4, 12), torch.randn(4, 5)

    def first_layer(code):
        proprio_in = (proprio - network.proprio_mean) / network.proprio_std
        inputs = [code, proprio_in] + ([network.auxiliary_head(code)] if auxiliary else [])
        return network.trunk[0](torch.cat(inputs, dim=-1))

    with torch.no_grad():
        torch.testing.assert_close(view(codes[0]) - view(codes[1]), first_layer(codes[0]) - first_layer(codes[1]))
        code_columns_only = codes[0] @ network.trunk[0].weight[:, :12].T
        assert torch.allclose(view(codes[0]), code_columns_only) == (not auxiliary)  # the estimate's path counts
    code = codes[0]
    assert consistency.code_view(network, "code")(code) is code


@pytest.mark.parametrize("field, value", [("samples", 0), ("episode_offset", -1), ("episode_offset", 4_999_990),
                                          ("learning_rate", 0.0), ("batch_size", 2.5), ("metric", "action")])
def test_bad_settings_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        ConsistencyConfig(**{**TINY.__dict__, field: value})


def test_a_round_from_an_averaged_student_files_the_average_as_an_earlier_stage(init, tmp_path):
    """The output describes its own stage only: the ``average`` record of the folder it started from
    (`tars train average`) moves into ``earlier_stages`` (`policy.student.student.fold_stage`)."""
    from policy.learn.averaging import average_students

    record = average_students([init, init], tmp_path / "soup")
    small = ConsistencyConfig(samples=30, updates=4, batch_size=8, checkpoint_every=20, seed=5)
    train_consistency(tmp_path / "soup", tmp_path / "round", small, progress=False)
    info = json.loads((tmp_path / "round" / "config.json").read_text())
    assert "average" not in info and info["consistency"]["config"]["updates"] == 4
    assert info["earlier_stages"][-1]["average"] == record

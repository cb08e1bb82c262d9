"""DAgger and the student folder, at a tiny scale with the scripted controller as the teacher:
beta schedules, the ring buffer, a run that writes a loadable student and resumes, a VTA run
whose network the student carries, and the collector running a student in its own cloud."""

import json
import zipfile

import numpy as np
import pytest

pytest.importorskip("mujoco")

import torch  # noqa: E402

from policy.learn.dagger import StudentBuffer, StudentConfig, beta_at, train_student  # noqa: E402
from policy.learn.resume import same_source, same_teacher  # noqa: E402
from policy.learn.vta import VTAConfig, train_vta  # noqa: E402
from policy.rollout.episodes import PolicySpec, collect  # noqa: E402
from policy.student.affordance import AffordanceModel  # noqa: E402
from policy.student.student import StudentPolicy  # noqa: E402

TINY = dict(points=160, buffer_size=200, batch_size=8, learning_starts=20, eval_episodes=1, hidden=(16,),
            components=2, threads=1)


def test_beta_schedules():
    decay = StudentConfig(beta="decay", beta_decay_steps=100)
    assert [beta_at(decay, s, 0) for s in (0, 50, 100, 400)] == [1.0, 0.5, 0.0, 0.0]
    tars = StudentConfig(beta="tars")
    assert [beta_at(tars, 0, u) for u in range(7)] == [0.6, 0.7, 0.8, 0.9, 1.0, 0.6, 0.7]


def test_buffer_overwrites_the_oldest_and_returns_what_was_stored():
    buffer = StudentBuffer(capacity=3, points=4, proprio_dim=2, action_dim=1)
    for k in range(5):
        inputs = {"points": np.full((4, 3), k), "features": np.full((4, 3), 0.5), "mask": np.ones(4, bool),
                  "proprio": np.full(2, k)}
        buffer.add(inputs, np.array([k]))
    assert buffer.size == 3
    assert sorted(buffer.arrays["actions"][:, 0]) == [2.0, 3.0, 4.0]
    batch = buffer.sample(np.random.default_rng(0), 50)
    torch.testing.assert_close(batch["points"][:, 0, 0], batch["actions"][:, 0])  # rows stay together


def test_a_buffer_extends_with_a_saved_one_oldest_first(tmp_path):
    def filled(capacity, values):
        buffer = StudentBuffer(capacity=capacity, points=4, proprio_dim=2, action_dim=1, auxiliary_dim=1)
        for k in values:
            buffer.add({"points": np.full((4, 3), k), "features": np.zeros((4, 3)), "mask": np.ones(4, bool),
                        "proprio": np.full(2, k)}, np.array([k]), np.array([-k]))
        return buffer

    filled(3, range(5)).save(tmp_path / "wrapped.npz")  # holds 2, 3, 4 with 2 in the middle row
    grown = filled(6, [10])
    grown.extend(tmp_path / "wrapped.npz")
    grown.extend(tmp_path / "wrapped.npz")  # one past capacity: 10, the oldest, goes
    assert grown.size == 6 and grown.next == 1
    assert list(grown.arrays["actions"][:, 0]) == [4, 2, 3, 4, 2, 3]
    assert list(grown.arrays["auxiliary"][:, 0]) == [-4, -2, -3, -4, -2, -3]
    assert list(grown.arrays["points"][:, 0, 0]) == [4, 2, 3, 4, 2, 3]
    with pytest.raises(ValueError, match="holds 3 slots, this run 6"):
        grown.load(tmp_path / "wrapped.npz")


@pytest.mark.parametrize("field, value", [("beta", "always"), ("learning_starts", 50_000), ("points", 64),
                                          ("seed", 7), ("update_every", 0), ("downsample_share", 1.5)])
def test_bad_settings_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        StudentConfig(**{field: value})


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("student")
    config = StudentConfig(steps=130, eval_every=65, beta_decay_steps=1_000_000, **TINY)
    state = train_student("Lift", config, out, "scripted", progress=False)
    return out, config, state


def test_a_run_writes_a_student_that_reloads_to_its_reference(run):
    out, config, state = run
    assert state["steps"] == 130 and state["updates"] == 130 - TINY["learning_starts"] + 1
    log = (out / "training.csv").read_text().splitlines()
    assert len(log) == 3 and (out / "learning_curve.png").stat().st_size > 1000
    # beta ~ 1: the scripted controller acted, and it lifts the bulb (~58 steps an episode)
    assert float(log[1].split(",")[6]) == 1.0
    reference = json.loads((out / "reference.json").read_text())
    student = StudentPolicy(out)
    inputs = {key: np.asarray(value, dtype=np.float32) for key, value in reference["inputs"].items()}
    inputs["mask"] = inputs["mask"].astype(bool)
    np.testing.assert_allclose(student.act(inputs), reference["action"], atol=1e-6)
    assert student.info["points"] == 160 and student.info["vta"] is None


def test_resume_continues_and_checks_its_settings(run, tmp_path):
    out, config, state = run
    with pytest.raises(ValueError, match="already holds"):
        train_student("Lift", config, out, "scripted", progress=False)
    with pytest.raises(ValueError, match="batch_size"):
        train_student("Lift", StudentConfig(**{**config.__dict__, "batch_size": 4}), out, "scripted", resume=True,
                      progress=False)
    with pytest.raises(ValueError, match="no readable"):
        train_student("Lift", config, tmp_path, "scripted", resume=True, progress=False)
    with pytest.raises(ValueError, match=r"is of \['Lift', 'scripted', None\], not \['Lift', 'another'"):
        train_student("Lift", config, out, "another", resume=True, progress=False)
    longer = StudentConfig(**{**config.__dict__, "steps": 195})
    resumed = train_student("Lift", longer, out, "scripted", resume=True, command="again", progress=False)
    assert resumed["steps"] == 195 and resumed["updates"] == state["updates"] + 65
    assert resumed["resumed_with"] == ["again"] and len(resumed["log"]) == 3


def test_a_run_can_start_from_a_trained_student(run, tmp_path):
    out, config, state = run
    # no gradient step within 30 steps: the new run's network is the old student's, unchanged
    frozen = StudentConfig(**{**config.__dict__, "steps": 30, "eval_every": 30, "learning_starts": 200})
    started = train_student("Lift", frozen, tmp_path / "a", "scripted", init=str(out), progress=False)
    assert started["updates"] == 0 and started["init"] == str(out)
    started_weights = torch.load(tmp_path / "a" / "student.pt", weights_only=True)
    for key, value in torch.load(out / "student.pt", weights_only=True).items():
        assert torch.equal(started_weights[key], value), key
    reference = json.loads((out / "reference.json").read_text())
    assert json.loads((tmp_path / "a" / "reference.json").read_text())["action"] == reference["action"]
    with pytest.raises(ValueError, match="started from"):
        train_student("Lift", frozen, tmp_path / "a", "scripted", resume=True, progress=False)
    wider = StudentConfig(**{**config.__dict__, "hidden": (32,)})
    with pytest.raises(ValueError, match=r"init: .* differs from this run in \['network'\]"):
        train_student("Lift", wider, tmp_path / "b", "scripted", init=str(out), progress=False)
    with pytest.raises(ValueError, match="init: expected a student folder"):
        train_student("Lift", config, tmp_path / "c", "scripted", init=str(tmp_path), progress=False)
    assert not (tmp_path / "b").exists() or not any((tmp_path / "b").iterdir())


def test_a_run_can_start_with_the_samples_of_earlier_runs(run, tmp_path):
    out, config, state = run
    with np.load(out / "checkpoint" / "buffer.npz") as stored:  # the fixture's run, maybe resumed
        size = int(stored["size"])
        oldest_first = np.roll(stored["actions"], size - int(stored["next"]), axis=0)[:size]
    # no gradient step, no wrap: the buffer is the earlier run's samples, oldest first, then this run's
    frozen = StudentConfig(**{**config.__dict__, "steps": 30, "eval_every": 30, "learning_starts": 200})
    started = train_student("Lift", frozen, tmp_path / "a", "scripted", aggregate=(str(out), str(out)),
                            progress=False)
    assert started["aggregate"] == [str(out), str(out)]
    with np.load(tmp_path / "a" / "checkpoint" / "buffer.npz") as grown:
        assert len(grown["actions"]) == 2 * size + frozen.buffer_size and int(grown["size"]) == 2 * size + 30
        np.testing.assert_array_equal(grown["actions"][:size], oldest_first)
        np.testing.assert_array_equal(grown["actions"][size:2 * size], oldest_first)
    assert json.loads((tmp_path / "a" / "config.json").read_text())["aggregate"] == [out.name, out.name]  # portable
    with pytest.raises(ValueError, match=r"aggregated \["):
        train_student("Lift", frozen, tmp_path / "a", "scripted", resume=True, progress=False)
    with pytest.raises(ValueError, match=r"aggregate: the run in .* differs from this one in points 160"):
        train_student("Lift", StudentConfig(**{**frozen.__dict__, "points": 320}), tmp_path / "b", "scripted",
                      aggregate=(str(out),), progress=False)
    with pytest.raises(ValueError, match="aggregate: expected a DAgger run folder"):
        train_student("Lift", frozen, tmp_path / "c", "scripted", aggregate=(str(tmp_path),), progress=False)
    assert not (tmp_path / "b").exists() and not (tmp_path / "c").exists()


def test_a_share_of_each_batch_trains_on_the_ds_cloud():
    from policy.learn.dagger import _downsampled

    buffer = StudentBuffer(capacity=50, points=640, proprio_dim=2, action_dim=1)
    for k in range(50):
        buffer.add({"points": np.full((640, 3), 0.5), "features": np.full((640, 3), 1.0),
                    "mask": np.ones(640, bool), "proprio": np.zeros(2)}, np.array([k]))
    batch = buffer.sample(np.random.default_rng(0), 400)
    thinned = _downsampled(batch, np.random.default_rng(1), share=0.5)
    rows = thinned["mask"].sum(1).numpy()
    assert set(rows) == {640, 160} and abs(np.mean(rows == 160) - 0.5) < 0.1  # 128 camera + 2 x 16 tactile
    empty = ~thinned["mask"]
    assert torch.all(thinned["points"][empty] == 0) and torch.all(thinned["features"][empty] == 0)
    assert torch.all(thinned["points"][~empty] == 0.5) and torch.equal(thinned["actions"], batch["actions"])
    assert "downsample_share" not in StudentConfig().definition()  # old cells keep their keys



def test_ds_episodes_store_and_act_on_the_sparse_cloud(tmp_path, monkeypatch):
    import policy.student.inputs as inputs_module
    from policy.student.inputs import DS_FACTOR, TACTILE_SLOTS, student_cloud, thinned_observation
    from policy.student.student import StudentNetworkPolicy

    camera, per_pad = TINY["points"] - TACTILE_SLOTS, TACTILE_SLOTS // 2
    thin = student_cloud(TINY["points"], DS_FACTOR)
    # the thinning itself: a subset of the real rows, the sparse cloud's count in each segment
    mask = np.ones(TINY["points"], np.int8)
    mask[camera + 40:camera + per_pad] = 0  # pad 0 has 40 contacts, pad 1 all 64
    kept = thinned_observation({"cloud_mask": mask}, DS_FACTOR, np.random.default_rng(0))["cloud_mask"].astype(bool)
    assert not np.any(kept & ~mask.astype(bool))
    assert [kept[:camera].sum(), kept[camera:camera + per_pad].sum(), kept[camera + per_pad:].sum()] == \
        [thin.num_points - thin.num_tactile, thin.num_tactile // 2, thin.num_tactile // 2]

    acted_on, thinned_calls = [], []
    act = StudentNetworkPolicy.act
    monkeypatch.setattr(StudentNetworkPolicy, "act", lambda self, x: acted_on.append(x["mask"].copy()) or act(self, x))
    thinning = inputs_module.thinned_observation
    monkeypatch.setattr(inputs_module, "thinned_observation",
                        lambda *a: thinned_calls.append(1) or thinning(*a))

    def run(share, out):  # beta 0 from the first step: the student acts on every collection step
        acted_on.clear()
        config = StudentConfig(steps=40, eval_every=40, beta_decay_steps=1, downsample_episodes=share, **TINY)
        train_student("Lift", config, out, "scripted", progress=False)
        stored = np.load(out / "checkpoint" / "buffer.npz")["mask"][:40].astype(bool)
        return stored, np.array(acted_on[:39])  # the evaluation episode's acts come after

    full, full_acts = run(0.0, tmp_path / "full")
    assert not thinned_calls  # at 0 nothing is thinned (and no coin is thrown: runs draw as before)
    sparse, sparse_acts = run(1.0, tmp_path / "sparse")
    assert np.all(full[:, :camera].sum(1) == camera) and np.all(full_acts[:, :camera].sum(1) == camera)
    assert np.all(sparse[:, :camera].sum(1) == thin.num_points - thin.num_tactile)  # 8 of 32 rows, stored
    assert np.array_equal(sparse_acts, sparse[1:40])  # and acted on: step k acts on what it stored
    assert "downsample_episodes" not in StudentConfig().definition()  # old cells keep their keys
    with pytest.raises(ValueError, match="downsample_episodes"):
        StudentConfig(downsample_episodes=-0.1)


def test_the_kept_student_can_be_a_moving_average_of_the_trained_one(tmp_path):
    from policy.learn.dagger import _follow
    from policy.networks.vtp import VTPNetwork

    trained, average = (VTPNetwork(StudentConfig(**TINY).network_config()) for _ in range(2))
    before = [p.clone() for p in average.parameters()]
    trained.proprio_mean.fill_(3.0)
    _follow(average, trained, 0.75)
    for mean, old, new in zip(average.parameters(), before, trained.parameters()):
        torch.testing.assert_close(mean, 0.75 * old + 0.25 * new)
    assert torch.all(average.proprio_mean == 3.0)

    config = StudentConfig(steps=60, eval_every=60, ema_decay=0.9, **TINY)
    state = train_student("Lift", config, tmp_path, "scripted", progress=False)
    stored = torch.load(tmp_path / "checkpoint" / "state.pt", weights_only=False)
    kept = torch.load(tmp_path / "student.pt", weights_only=True)
    assert state["updates"] == 41 and state["best"]["steps"] == 60  # one evaluation, at the end
    for key in kept:  # the kept student is the checkpoint's average, not its trained network
        assert torch.equal(kept[key], stored["average"][key]), key
    assert any(not torch.equal(stored["average"][key], stored["network"][key]) for key in kept)
    longer = StudentConfig(**{**config.__dict__, "steps": 80})
    resumed = train_student("Lift", longer, tmp_path, "scripted", resume=True, progress=False)
    assert resumed["updates"] == 61
    with pytest.raises(ValueError, match="ema_decay"):
        StudentConfig(ema_decay=1.0)
    assert "ema_decay" not in StudentConfig().definition()


def test_resume_knows_a_teacher_or_vta_folder_however_it_is_spelt(tmp_path, monkeypatch):
    (tmp_path / "teacher").mkdir()
    (tmp_path / "other").mkdir()
    monkeypatch.chdir(tmp_path)
    assert same_source(str(tmp_path / "teacher"), "teacher") and same_source("teacher", "./teacher/")
    assert not same_source("teacher", "other") and not same_source("teacher", "missing")
    assert same_source("scripted", "scripted") and same_source(None, None)
    assert not same_source(None, "teacher") and not same_source("scripted", None)


def test_a_teacher_copied_elsewhere_or_saved_again_is_the_same_teacher(tmp_path):
    def archive(folder, weights, settings):
        (tmp_path / folder).mkdir()
        with zipfile.ZipFile(tmp_path / folder / "teacher.zip", "w") as contents:
            contents.writestr("policy.pth", weights)
            contents.writestr("data", settings)
        return str(tmp_path / folder)

    first = archive("first", b"weights", b"replay settings")
    copied = archive("copied", b"weights", b"no replay settings")
    retrained = archive("retrained", b"other weights", b"replay settings")
    assert same_teacher(first, copied) and same_teacher(first, first)
    assert not same_teacher(first, retrained) and not same_teacher(first, "scripted")
    assert not same_teacher(first, str(tmp_path / "missing")) and same_teacher("scripted", "scripted")


def test_the_collector_runs_a_student_in_its_cloud(run):
    out, _, _ = run
    episode = collect("Lift", PolicySpec(str(out)), [5], progress=False)[0]
    assert episode.length >= 1 and episode.policy == str(out)
    from policy.student.student import student_environment

    mode, kwargs = student_environment(out, downsample=4)
    assert mode == "full" and kwargs["cloud"].num_points == 40 and kwargs["cloud"].num_tactile == 32
    downsampled = collect("Lift", PolicySpec(str(out), downsample=4), [5], progress=False)[0]
    assert downsampled.length >= 1
    with pytest.raises(ValueError, match="downsample"):
        PolicySpec("scripted", downsample=4).environment()


def test_a_vta_run_and_a_student_that_carries_it(tmp_path):
    vta_dir = tmp_path / "vta"
    config = VTAConfig(label="hindsight", episodes=2, points=160, steps=4, eval_every=2, batch_size=2, threads=1)
    info = train_vta("Lift", config, vta_dir, "scripted", progress=False)
    assert info["metrics"]["own"]["positives"] > 0 and 0.0 <= info["metrics"]["own"]["auroc"] <= 1.0
    assert (vta_dir / "affordance.png").stat().st_size > 1000
    with pytest.raises(ValueError, match="label"):
        train_vta("Lift", VTAConfig(**{**config.__dict__, "label": "contact"}), vta_dir, "scripted", resume=True,
                  progress=False)
    model = AffordanceModel.load(vta_dir)
    from policy.rollout.episodes import make_env
    from policy.student.inputs import student_cloud

    observation, _ = make_env("Lift", "full", cloud=student_cloud(160)).reset(seed=2)
    affordance = model.predict(observation)
    empty = observation["cloud_mask"] == 0
    assert empty.any() and np.all(affordance[empty] == 0) and np.all((0 <= affordance) & (affordance <= 1))

    student_dir = tmp_path / "student"
    train_student("Lift", StudentConfig(steps=30, eval_every=30, **TINY), student_dir, "scripted", str(vta_dir),
                  progress=False)
    student = StudentPolicy(student_dir)
    assert student.vta is not None and student.info["vta"] == "vta"
    np.testing.assert_allclose(student.vta.predict(observation), affordance, atol=1e-6)
    with pytest.raises(ValueError, match="init: .* reads another affordance network than vta None"):
        train_student("Lift", StudentConfig(steps=30, eval_every=30, **TINY), tmp_path / "no-vta", "scripted",
                      init=str(student_dir), progress=False)


def test_the_paper_configuration_runs_at_tiny_scale():
    """8192 points (128 tactile) from the 8x camera, which sees about as many points above the
    table as the cloud has camera rows; the student's network and the VTA take the whole cloud."""
    from policy.learn.dagger import StudentConfig
    from policy.networks.vtp import VTPNetwork
    from policy.rollout.episodes import make_env
    from policy.student.inputs import student_cloud
    from policy.student.student import StudentNetworkPolicy

    env = make_env("Lift", "full", cloud=student_cloud(8192))
    observation, _ = env.reset(seed=1)
    hits, _ = env.unwrapped.camera.points(env.unwrapped.data)
    assert len(hits) > 0.9 * 8064  # the default camera: about 1,000
    assert observation["cloud"].shape == (8192, 3) and observation["cloud_mask"][:8064].all()
    assert observation["cloud"][:8064, 2].min() >= 0.005  # no table plane
    torch.manual_seed(0)
    student = StudentNetworkPolicy(VTPNetwork(StudentConfig(points=8192, hidden=(16,)).network_config()),
                                   AffordanceModel("hindsight"))
    action = student(observation)
    assert action.shape == (5,) and np.all(np.abs(action) <= 1)


def test_the_auxiliary_head_learns_where_the_object_and_goal_are(tmp_path):
    """With ``auxiliary_weight`` the buffer holds the privileged targets of every visited state
    and the head on the cloud code is trained on them; the student still acts from the mixture."""
    from policy.envs.base import STATE
    from policy.learn.dagger import _update
    from policy.networks.vtp import VTPNetwork
    from policy.rollout.episodes import make_env
    from policy.student.inputs import AUXILIARY_DIM, POINT_SCALE, auxiliary_targets, student_cloud

    observation, _ = make_env("PickPlace", "full", cloud=student_cloud(160)).reset(seed=3)
    state = observation["state"]
    target = auxiliary_targets(observation)
    np.testing.assert_allclose(target[:3] * POINT_SCALE, state[STATE["object_pos"]] - state[STATE["tcp_pos"]], atol=1e-6)
    np.testing.assert_allclose(target[3:] * POINT_SCALE, state[STATE["goal"]] - state[STATE["tcp_pos"]], atol=1e-6)

    config = StudentConfig(steps=40, eval_every=40, auxiliary_weight=1.0, **TINY)
    assert config.network_config().auxiliary_outputs == AUXILIARY_DIM
    assert "auxiliary_weight" not in StudentConfig(**TINY).definition()  # old cells keep their keys
    assert StudentConfig(**TINY).network_config().auxiliary_outputs == 0
    train_student("PickPlace", config, tmp_path / "run", "scripted", progress=False)
    # The run's checkpointed buffer holds the targets beside the inputs, and the head, trained
    # through the same update, fits a fixed batch of them.
    archive = np.load(tmp_path / "run" / "checkpoint" / "buffer.npz")
    assert archive["auxiliary"].shape[1] == AUXILIARY_DIM and np.abs(archive["auxiliary"][:40]).sum() > 0
    torch.manual_seed(0)
    network = VTPNetwork(config.network_config())
    optimiser = torch.optim.Adam(network.parameters(), lr=1e-3)
    buffer = StudentBuffer(40, 160, config.network_config().proprio_dim, 5, AUXILIARY_DIM)
    for key in buffer.arrays:
        buffer.arrays[key][...] = archive[key][:40]
    buffer.size = 40
    batch = buffer.sample(np.random.default_rng(0), 32)

    def auxiliary_error():
        with torch.no_grad():
            code = network.encoder(batch["points"], batch["features"], batch["mask"])
            return float((network.auxiliary(code) - batch["auxiliary"]).square().mean())

    before = auxiliary_error()
    for _ in range(60):
        _update(network, optimiser, batch, auxiliary_weight=1.0)
    assert auxiliary_error() < 0.2 * before
    with pytest.raises(ValueError, match="auxiliary"):
        VTPNetwork(StudentConfig(**TINY).network_config()).auxiliary(torch.zeros(1, 256))
    with pytest.raises(ValueError, match="auxiliary_weight"):
        StudentConfig(auxiliary_weight=-1.0)
    with pytest.raises(ValueError, match="auxiliary_input"):
        StudentConfig(auxiliary_input=True)  # an estimate needs the head's loss
    assert StudentConfig(auxiliary_weight=1.0, auxiliary_input=True).network_config().auxiliary_input
    assert "auxiliary_input" not in StudentConfig(**TINY).definition()

"""Bubble calibration on frames synthesised with the FEM forward model (known parameters)."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibration.bubble import (Calibration, CalibrationConfig, MeasuredFrames, fit_membrane, fit_mount,
                                fit_parameters)
from calibration.errors import error_table
from fem import BubbleModel, elliptic_dome
from fem.synthetic import gaussian_press_forces
from tactile.bubble.description import ForceTorqueMount
from tactile.bubble.lifting import Observation

TRUE_STIFFNESS, TRUE_POISSON = 1500.0, 0.4
TRUE_ROTATION = Rotation.from_rotvec([0.3, -1.1, 0.5]).as_matrix()
TRUE_BIAS = np.array([-0.4, 0.6, -0.5])  # N
DATA = Path(__file__).resolve().parents[2] / "data"


def synthetic_frames(n_frames=12, hidden_share=0.3, seed=0):
    """Presses at several places with shear, observed exactly except for some unloaded vertices.

    Hidden vertices lie far from the press (like those out of the camera's view), so the
    zero-force fill reconstructs them exactly.
    """
    rng = np.random.default_rng(seed)
    vertices, triangles, rim = elliptic_dome(n_vertices=200, rim_z=0.054, centre=(0.04025, 0.0), height=0.03)
    model = BubbleModel(vertices, triangles, rim, stiffness=TRUE_STIFFNESS, poisson=TRUE_POISSON)
    top = vertices[np.argmax(vertices[:, 2])]
    observations, delta_p, nets = [], [], []
    for k in range(n_frames):
        load = 0.0 if k < 2 else rng.uniform(0.4, 1.0)  # two contact-free frames
        centre = top + np.array([rng.uniform(-0.02, 0.02), rng.uniform(-0.01, 0.01), 0.0])
        shear = (rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), 0.0)
        forces = gaussian_press_forces(model, centre, 5000.0 * load, 0.008, shear=shear)
        dp = 300.0 * load
        displacements = model.displacements_under(forces, dp)
        far = np.linalg.norm(vertices - centre, axis=1) > 0.04
        observed = model.interior & ~(far & (rng.random(len(vertices)) < hidden_share))
        observations.append(Observation(np.where(observed[:, None], displacements, 0.0), observed))
        delta_p.append(dp)
        nets.append(forces[model.interior].sum(axis=0))
    nets = np.array(nets)
    raw = nets @ TRUE_ROTATION + TRUE_BIAS  # F/T readings: nets = R (raw - b)
    start = model.with_parameters(stiffness=800.0, poisson=0.5)
    return MeasuredFrames(start, observations, np.array(delta_p), raw), nets


def nominal_mount(calibrate):
    return ForceTorqueMount(columns=tuple(f"c{k}" for k in range(6)), rotation=np.eye(3),
                            force_bias=np.zeros(3), torque_bias=np.zeros(3), calibrate=calibrate)


def test_recovers_known_parameters_and_mount():
    measured, nets = synthetic_frames()
    config = CalibrationConfig(poisson_grid=(0.3, 0.4, 0.5), sparsity_scales_m=(0.0,), stiffness_steps=6,
                               refine_steps=12)
    stiffness, poisson, scale, loss, rotation, bias, estimated, n_contact, _ = fit_parameters(
        [measured], nominal_mount(True), config)
    # Exact displacements: the direct estimate at the true parameters reproduces the forces, so
    # the search must land on them; the golden search's bracket after 12 steps is ~0.3 % wide.
    assert stiffness == pytest.approx(TRUE_STIFFNESS, rel=0.01)
    assert poisson == TRUE_POISSON and scale == 0.0
    angle = np.degrees(Rotation.from_matrix(rotation @ TRUE_ROTATION.T).magnitude())
    assert angle < 0.5
    np.testing.assert_allclose(bias, TRUE_BIAS, atol=0.02)
    np.testing.assert_allclose(estimated, nets, atol=0.05)
    assert n_contact == 10


def test_known_mount_is_used_not_fitted():
    measured, _ = synthetic_frames()
    mount = ForceTorqueMount(columns=tuple(f"c{k}" for k in range(6)), rotation=TRUE_ROTATION,
                             force_bias=TRUE_BIAS, torque_bias=np.zeros(3), calibrate=False)
    config = CalibrationConfig(poisson_grid=(0.4,), sparsity_scales_m=(0.0,), refine_steps=12)
    stiffness, _, _, _, rotation, bias, _, _, _ = fit_parameters([measured], mount, config)
    assert stiffness == pytest.approx(TRUE_STIFFNESS, rel=0.01)
    np.testing.assert_array_equal(rotation, TRUE_ROTATION)


def test_refuses_contact_free_frames():
    measured, _ = synthetic_frames(n_frames=6)
    free = MeasuredFrames(measured.model, measured.observations[:2] * 3, measured.delta_p[[0, 1] * 3],
                          measured.raw_forces[[0, 1] * 3])
    with pytest.raises(ValueError, match="show contact"):
        fit_parameters([free], nominal_mount(True), CalibrationConfig())


def test_fit_mount_is_robust_to_an_outlier():
    rng = np.random.default_rng(1)
    estimated = rng.normal(size=(20, 3))
    raw = estimated @ TRUE_ROTATION + TRUE_BIAS
    raw[3] += [5.0, -5.0, 5.0]  # one corrupted F/T sample
    rotation, bias, residual = fit_mount(estimated, raw, huber=0.1)
    assert np.degrees(Rotation.from_matrix(rotation @ TRUE_ROTATION.T).magnitude()) < 1.0
    assert residual[3] > 5.0 and np.median(residual) < 0.05


def test_error_table_per_axis():
    truth = np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0.0, 1.0]])
    table = error_table(truth + [0.1, 0.0, 0.0], truth, normals=np.tile([1.0, 0.0, 0.0], (3, 1)))
    np.testing.assert_allclose(table["rmse_n"], [0.1, 0.0, 0.0], atol=1e-12)
    assert table["normal_rmse_n"] == pytest.approx(0.1) and table["shear_rmse_n"] == pytest.approx(0.0)
    assert table["magnitude_corr"] > 0.99


def test_calibration_json_round_trip_and_rejects_corrupt(tmp_path):
    calibration = Calibration(sensor="s", stiffness=1000.0, poisson=0.45, sparsity=1e-6,
                              mount=nominal_mount(False), mount_fitted=True, config=CalibrationConfig(),
                              front_end={}, data=[{"recording": "r", "rows": [1, 2]}], report={"fit_seconds": 1.0},
                              command="tars calibrate r")
    path = calibration.save(tmp_path / "c.json")
    assert [p.name for p in tmp_path.iterdir()] == ["c.json"]  # no temporary file left behind
    loaded = Calibration.load(path)
    assert (loaded.stiffness, loaded.poisson, loaded.sparsity, loaded.mount_fitted) == (1000.0, 0.45, 1e-6, True)
    assert loaded.config == calibration.config
    data = json.loads(path.read_text())
    assert data["format_version"] == 1 and data["command"] == "tars calibrate r"
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match="bad.json"):
        Calibration.load(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text(json.dumps({"format_version": 1, "kind": "gelsight_adjustment"}))
    with pytest.raises(ValueError, match="not a bubble calibration"):
        Calibration.load(tmp_path / "other.json")


# Which membrane model: frames whose forces come from a known membrane model.

def dented_frames(truth_model, n_frames=10, seed=0):
    """Wide dents of 4-10 mm with a slide (far past the linear range, and reaching the rim, which
    the net force depends on), their exact forces from ``truth_model``'s direct estimate."""
    rng = np.random.default_rng(seed)
    vertices = truth_model.vertices
    top = vertices[np.argmax(vertices[:, 2])]
    observations, delta_p, nets = [], [], []
    for k in range(n_frames):
        depth = 0.0 if k < 2 else rng.uniform(0.004, 0.010)  # m; two contact-free frames
        centre = top + np.array([rng.uniform(-0.02, 0.02), rng.uniform(-0.01, 0.01), 0.0])
        slide = np.array([rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), 0.0]) * 0.5 * depth
        bump = np.exp(-(np.linalg.norm(vertices - centre, axis=1) / 0.025) ** 2)[:, None]
        displacements = bump * (-depth * truth_model.vertex_normals + slide)
        displacements[truth_model.rim] = 0.0
        dp = 3.0e4 * depth  # Pa: the air compressed by the dent
        observations.append(Observation(displacements, truth_model.interior.copy()))
        delta_p.append(dp)
        nets.append(truth_model.estimate(displacements, dp).forces[truth_model.interior].sum(axis=0))
    start = truth_model.with_parameters(stiffness=800.0, poisson=0.5, membrane="linear")
    return MeasuredFrames(start, observations, np.array(delta_p), np.array(nets))


@pytest.mark.parametrize("truth", ["nonlinear", "linear"])
@pytest.mark.parametrize("fit_the_mount", [False, True])
def test_auto_picks_the_membrane_model_that_made_the_frames(truth, fit_the_mount):
    vertices, triangles, rim = elliptic_dome(n_vertices=200, rim_z=0.054, centre=(0.04025, 0.0), height=0.03)
    model = BubbleModel(vertices, triangles, rim, stiffness=TRUE_STIFFNESS, poisson=TRUE_POISSON, membrane=truth)
    measured = dented_frames(model)
    config = CalibrationConfig(sparsity_scales_m=(0.0,), refine_steps=12, membrane="auto")
    chosen, ratio, fit, candidates = fit_membrane([measured], nominal_mount(fit_the_mount), config)
    assert chosen == truth and ratio == (1.0 if truth == "nonlinear" else None)
    assert set(candidates) == {"linear", "nonlinear"}
    other = "linear" if truth == "nonlinear" else "nonlinear"
    # Measured: the true model's net-force RMSE 0.0005-0.12 N, the other's 0.32-0.53 N (peak 4 N).
    assert candidates[other]["vector_rmse_n"] > 2.5 * candidates[truth]["vector_rmse_n"], candidates
    assert fit[3] == candidates[truth]["huber_loss_n2"]
    single = fit_membrane([measured], nominal_mount(fit_the_mount), replace(config, membrane=other))
    assert single[0] == other and set(single[3]) == {other}


def test_the_fit_finds_the_rest_height_that_made_the_frames():
    vertices, triangles, rim = elliptic_dome(n_vertices=200, rim_z=0.054, centre=(0.04025, 0.0), height=0.03)
    model = BubbleModel(vertices, triangles, rim, stiffness=TRUE_STIFFNESS, poisson=TRUE_POISSON, membrane="nonlinear",
                        rest_height_ratio=0.96)
    measured = dented_frames(model)
    config = CalibrationConfig(sparsity_scales_m=(0.0,), refine_steps=12, membrane="nonlinear",
                               rest_height_ratios=(1.0, 0.96, 0.92))
    chosen, ratio, fit, candidates = fit_membrane([measured], nominal_mount(False), config)
    assert (chosen, ratio) == ("nonlinear", 0.96)
    # As with an unstressed truth (1455 N/m, |e| RMSE 0.055 N; not traced), the fitted E*t comes
    # out a few % low: measured 1434 N/m.
    assert abs(fit[0] / TRUE_STIFFNESS - 1) < 0.05 and fit[1] == TRUE_POISSON
    errors = {c["rest_height_ratio"]: c["vector_rmse_n"] for c in candidates.values()}
    # Measured: 0.27 N unstressed, 0.10 N at the true 0.96, 0.15 N at 0.92.
    assert min(errors[1.0], errors[0.92]) > 1.3 * errors[0.96], errors


def test_the_rest_height_survives_the_file_round_trip_and_is_checked(tmp_path):
    config = CalibrationConfig(membrane="nonlinear", rest_height_ratios=(1.0, 0.97))
    calibration = Calibration(sensor="s", stiffness=1200.0, poisson=0.4, sparsity=2e-6, mount=None,
                              mount_fitted=False, config=config, front_end={}, data=[], membrane="nonlinear",
                              rest_height_ratio=0.97)
    loaded = Calibration.load(calibration.save(tmp_path / "c.json"))
    assert loaded == calibration and loaded.sensor_parameters()["rest_height_ratio"] == 0.97
    vertices, triangles, rim = elliptic_dome(n_vertices=200, rim_z=0.054, centre=(0.04025, 0.0), height=0.03)
    rest = loaded.membrane_model(vertices, triangles, rim).rest_vertices
    np.testing.assert_allclose(rest[:, 2] - 0.054, 0.97 * (vertices[:, 2] - 0.054), atol=1e-12)
    data = json.loads((tmp_path / "c.json").read_text())
    for bad in (0.0, 1.5, 0.98):  # out of range, or not a ratio the fit searched
        (tmp_path / "c.json").write_text(json.dumps({**data, "parameters": {**data["parameters"],
                                                                            "rest_height_ratio": bad}}))
        with pytest.raises(ValueError, match="rest_height_ratio"):
            Calibration.load(tmp_path / "c.json")
    with pytest.raises(ValueError, match="rest_height_ratios"):
        CalibrationConfig(rest_height_ratios=(1.0, 0.97))  # the linear membrane has no rest shape
    with pytest.raises(ValueError, match="rest_height_ratios"):
        CalibrationConfig(membrane="nonlinear", rest_height_ratios=(0.0,))


def test_the_fit_finds_the_stiffness_of_a_membrane_inflated_to_its_reference():
    # A reference that is an inflation's equilibrium (a lowered dome blown up at 1500 Pa), frames from
    # the model whose rest shape is found from it (`fem.rest_shape`, again at every E*t tried): the fit
    # finds E*t, and candidates at which no rest shape inflates to the reference count as infeasible.
    from fem import geometry
    from fem.nonlinear import NonlinearMembrane, solve_equilibrium

    gauge = 1500.0
    vertices, triangles, rim = elliptic_dome(n_vertices=200, rim_z=0.054, centre=(0.04025, 0.0), height=0.03)
    rest = geometry.lowered_dome(vertices, rim, 0.9)
    free = np.flatnonzero(np.repeat(~np.isin(np.arange(len(rest)), rim), 3))
    inflation = solve_equilibrium(NonlinearMembrane.build(rest, triangles, rim, TRUE_STIFFNESS, TRUE_POISSON),
                                  np.zeros_like(rest), gauge, free)
    truth = BubbleModel(rest + inflation.displacements, triangles, rim, stiffness=TRUE_STIFFNESS, poisson=TRUE_POISSON,
                        membrane="nonlinear", reference_gauge=gauge, inflated_rest=True)
    measured = replace(dented_frames(truth), model=truth.with_parameters(stiffness=1000.0))
    # One Poisson ratio: the greedy search's choice of it on the coarse grid is another test's matter
    # (with three it picks 0.5 on the grid, then 0.4 at 1397 N/m).
    config = CalibrationConfig(sparsity_scales_m=(0.0,), refine_steps=12, membrane="nonlinear",
                               poisson_grid=(TRUE_POISSON,))
    fit = fit_parameters([measured], nominal_mount(False), config, membrane="nonlinear")
    assert abs(fit[0] / TRUE_STIFFNESS - 1) < 0.01 and fit[3] < 1e-4, fit[:4]  # 200 and 502 N/m: infeasible (measured)
    with pytest.raises(ValueError, match="stiffness_bounds"):  # far too soft: no rest shape anywhere
        fit_parameters([measured], nominal_mount(False), replace(config, stiffness_bounds=(10.0, 30.0)),
                       membrane="nonlinear")


def test_an_equilibrium_reference_takes_no_rest_height_search():
    from calibration.bubble import calibrate
    from tactile.bubble import FrontEndConfig, LiftConfig, load_sensor, open_recording

    recording = open_recording(DATA / "recordings" / "sim-sphere-0")
    front_end = FrontEndConfig(lift=LiftConfig(equilibrium_reference=True, rest_stiffness_n_per_m=950.0))
    config = CalibrationConfig(membrane="nonlinear", rest_height_ratios=(1.0, 0.97))
    with pytest.raises(ValueError, match="rest_height_ratios"):
        calibrate([(recording, [4, 8, 12, 16, 19])], load_sensor(DATA / "sensors" / "sim-bubble.json"), config, front_end)


def test_membrane_model_survives_the_file_round_trip(tmp_path):
    vertices, triangles, rim = elliptic_dome(n_vertices=200, rim_z=0.054, centre=(0.04025, 0.0), height=0.03)
    calibration = Calibration(sensor="s", stiffness=1200.0, poisson=0.4, sparsity=2e-6, mount=None,
                              mount_fitted=False, config=CalibrationConfig(membrane="auto"), front_end={}, data=[],
                              membrane="nonlinear")
    loaded = Calibration.load(calibration.save(tmp_path / "c.json"))
    assert loaded == calibration and loaded.membrane == "nonlinear"
    assert json.loads((tmp_path / "c.json").read_text())["parameters"]["membrane"] == "nonlinear"
    assert loaded.sensor_parameters()["membrane"] == "nonlinear"
    rebuilt, original = loaded.membrane_model(vertices, triangles, rim), calibration.membrane_model(vertices, triangles, rim)
    assert (rebuilt.membrane, rebuilt.stiffness, rebuilt.poisson) == ("nonlinear", 1200.0, 0.4)
    displacements = dented_frames(original, n_frames=3).observations[-1].displacements
    np.testing.assert_array_equal(rebuilt.estimate(displacements, 50.0).forces,
                                  original.estimate(displacements, 50.0).forces)
    linear = BubbleModel(vertices, triangles, rim, stiffness=1200.0, poisson=0.4).estimate(displacements, 50.0)
    assert np.abs(linear.forces - rebuilt.estimate(displacements, 50.0).forces).max() > 1e-3  # N: not linear


def test_the_reference_force_survives_the_file_round_trip_and_is_checked(tmp_path):
    calibration = Calibration(sensor="s", stiffness=1200.0, poisson=0.4, sparsity=2e-6, mount=None,
                              mount_fitted=False, config=CalibrationConfig(force_scaled_sparsity=True), front_end={},
                              data=[], reference_force_n=0.9)
    loaded = Calibration.load(calibration.save(tmp_path / "c.json"))
    assert loaded == calibration and loaded.sensor_parameters()["reference_force_n"] == 0.9
    data = json.loads((tmp_path / "c.json").read_text())
    assert data["parameters"]["sparsity_reference_force_n"] == 0.9
    for bad in (0.0, -1.0, "1 N"):
        (tmp_path / "c.json").write_text(json.dumps({**data, "parameters": {**data["parameters"],
                                                                            "sparsity_reference_force_n": bad}}))
        with pytest.raises(ValueError, match="c.json: parameters.sparsity_reference_force_n: expected a finite number"):
            Calibration.load(tmp_path / "c.json")
    for parameters, config, message in (
            ({}, {"force_scaled_sparsity": True}, "sparsity_reference_force_n: missing, but the fit's "
                                                  "config.force_scaled_sparsity is True"),
            ({"sparsity_reference_force_n": 0.9}, {"force_scaled_sparsity": False}, "present, but")):
        kept = {k: v for k, v in data["parameters"].items() if k != "sparsity_reference_force_n"}
        (tmp_path / "c.json").write_text(json.dumps({**data, "parameters": {**kept, **parameters},
                                                     "config": {**data["config"], **config}}))
        with pytest.raises(ValueError, match=message):
            Calibration.load(tmp_path / "c.json")
    with pytest.raises(ValueError, match="reference_force_n: expected a force > 0 N or None, got 0.0"):
        replace(calibration, reference_force_n=0.0)
    shipped = Calibration.load(DATA / "calibrations" / "punyo-press.json")  # written before the field
    assert shipped.reference_force_n is None and shipped.sensor_parameters()["reference_force_n"] is None


def test_a_file_without_the_membrane_field_loads_as_linear(tmp_path):
    shipped = Calibration.load(DATA / "calibrations" / "punyo-press.json")  # written before the field
    assert "membrane" not in json.loads((DATA / "calibrations" / "punyo-press.json").read_text())["parameters"]
    assert shipped.membrane == "linear" and shipped.config.membrane == "linear"
    assert shipped.sensor_parameters()["membrane"] == "linear"


def test_bad_membrane_values_are_refused_by_name(tmp_path):
    with pytest.raises(ValueError, match="membrane: expected one of .*'auto'.*got 'quadratic'"):
        CalibrationConfig(membrane="quadratic")
    with pytest.raises(ValueError, match="membrane: expected one of"):
        Calibration(sensor="s", stiffness=1000.0, poisson=0.4, sparsity=0.0, mount=None, mount_fitted=False,
                    config=CalibrationConfig(), front_end={}, data=[], membrane="auto")  # a choice, not a model
    measured = dented_frames(BubbleModel(*elliptic_dome(n_vertices=200)[:2]), n_frames=6)
    with pytest.raises(ValueError, match="membrane: expected one of"):
        fit_parameters([measured], nominal_mount(False), CalibrationConfig(), membrane="auto")
    good = Calibration(sensor="s", stiffness=1000.0, poisson=0.4, sparsity=0.0, mount=None, mount_fitted=False,
                       config=CalibrationConfig(), front_end={}, data=[]).to_dict()
    for parameters, message in (({"membrane": "quadratic"}, "c.json: parameters.membrane: expected one of"),
                                ({"membrane": "nonlinear"}, "parameters.membrane: 'nonlinear', but the fit's "
                                                            "config.membrane asked for 'linear'"),
                                ({"membrane_model": "linear"}, r"parameters: unknown field\(s\) \['membrane_model'\]")):
        data = {**good, "parameters": {**good["parameters"], **parameters}}
        (tmp_path / "c.json").write_text(json.dumps(data))
        with pytest.raises(ValueError, match=message):
            Calibration.load(tmp_path / "c.json")
    data = {**good, "config": {**good["config"], "membrane": "both"}}
    (tmp_path / "c.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match="c.json: config: membrane: expected one of"):
        Calibration.load(tmp_path / "c.json")


def test_calibrate_command_offers_the_membrane_choice():
    import argparse

    from calibration.commands import add_calibrate_arguments

    parser = argparse.ArgumentParser()
    add_calibrate_arguments(parser)
    base = ["rec", "--sensor", "s.json", "--out", "c.json"]
    assert parser.parse_args(base).membrane == "linear"  # the default: the shipped figures' model
    assert parser.parse_args(base + ["--membrane", "auto"]).membrane == "auto"
    with pytest.raises(SystemExit):
        parser.parse_args(base + ["--membrane", "quadratic"])
    assert parser.parse_args(base).refit is None
    assert parser.parse_args(base + ["--refit", "support"]).refit == "support"
    with pytest.raises(SystemExit):
        parser.parse_args(base + ["--refit", "ring"])


def test_demo_offers_the_membrane_choice():
    import argparse

    from calibration.demo import add_demo_arguments

    parser = argparse.ArgumentParser()
    add_demo_arguments(parser)
    assert parser.parse_args([]).membrane == "linear"
    assert parser.parse_args(["--membrane", "nonlinear"]).membrane == "nonlinear"
    with pytest.raises(SystemExit):
        parser.parse_args(["--membrane", "stiff"])
    assert parser.parse_args(["--refit", "support+ring"]).refit == "support+ring"


def test_the_demo_calibrates_and_records_with_its_refit(monkeypatch, tmp_path):
    """``tars demo --refit``: the simulated bubble's calibration fits with the refit in its front end
    and records it in the command (`calibration.bubble.calibrate` stopped at its call)."""
    import calibration.bubble as bubble
    from calibration.demo import run_simulated

    class Called(Exception):
        pass

    def stop(sources, description, config, front_end, progress, command):
        raise Called(front_end, command)

    monkeypatch.setattr(bubble, "calibrate", stop)
    for refit in (None, "support"):
        with pytest.raises(Called) as called:
            run_simulated(tmp_path, DATA, membrane="nonlinear", refit=refit)
        front_end, command = called.value.args
        assert front_end.refit == refit
        assert command.endswith(" --refit support") == (refit == "support")


def test_a_fit_with_the_refit_lands_nearer_the_true_stiffness():
    """With exact displacements and a fixed, large lambda, the lasso's shrinkage is what the fit
    must absorb: without the refit it takes E*t 13% too stiff, so that its shrunk forces match
    the F/T; with the "support" refit in the loop it lands within 3% (measured: 1693 and 1542
    N/m against 1500), and the Huber loss is 19 times lower."""
    measured, _ = synthetic_frames()
    mount = replace(nominal_mount(False), rotation=TRUE_ROTATION, force_bias=TRUE_BIAS)
    config = CalibrationConfig(poisson_grid=(TRUE_POISSON,), sparsity_scales_m=(1e-2,), refine_steps=12)
    plain = fit_parameters([measured], mount, config)
    refitted = fit_parameters([measured], mount, config, refit="support")
    assert plain[0] > 1.10 * TRUE_STIFFNESS
    assert refitted[0] == pytest.approx(TRUE_STIFFNESS, rel=0.04)
    assert refitted[3] < 0.1 * plain[3]

"""The shipped simulated-bubble calibrations on a press they were not fitted on.

`sim-box_edge-1` is the held-out press ``tars demo`` plots: its light frames are where the
linear membrane reads low. The files were fitted on 4 frames of the first press of each
indenter (the commands are recorded in them); `sim-bubble-nonlinear-scaled.json` is the nonlinear
fit with force-scaled sparsity (`tactile.bubble.sensor`), `sim-bubble-prestressed.json` the nonlinear
fit over rest shapes (`CalibrationConfig.rest_height_ratios`), `sim-bubble-prestressed-scaled.json` that
fit with force-scaled sparsity, `sim-bubble-equilibrium.json` the force-scaled nonlinear fit about an
equilibrium reference (`LiftConfig.equilibrium_reference`: the inflation of a stress-free dome fitted
to the reference depth, at the E*t the depth prefers), `sim-bubble-refit.json` that fit with every
frame's shrinkage removed by the support refit (`FrontEndConfig.refit`, `fem.debias`).
"""

import dataclasses
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from calibration.bubble import Calibration
from calibration.bubble_estimates import estimate_recording, pooled_errors, simulated_split
from tactile.bubble import load_sensor, open_recording

DATA = Path(__file__).resolve().parents[2] / "data"
HELD_OUT = DATA / "recordings" / "sim-box_edge-1"
PEAK_FRAME = 9  # the frame of the largest true |F| in HELD_OUT
# Net force (N, mesh frame) at PEAK_FRAME, as the shipped files gave it when they were made
# (true: -0.032, 0.307, -1.121 N).
REFERENCE_PEAK_FORCE = {"sim-bubble.json": (0.0351, 0.1244, -0.6864),
                        "sim-bubble-nonlinear.json": (-0.0172, 0.2049, -0.9147),
                        "sim-bubble-nonlinear-scaled.json": (-0.0172, 0.2048, -0.9149),
                        "sim-bubble-prestressed.json": (0.0043, 0.2275, -0.8162),
                        "sim-bubble-prestressed-scaled.json": (0.0021, 0.2279, -0.8305),
                        "sim-bubble-equilibrium.json": (0.0346, 0.2094, -0.8682),
                        "sim-bubble-refit.json": (-0.0193, 0.2571, -1.0021)}
LIGHT_FRAME = 4  # a press-in frame, true |F| 0.60 N (0.235, -0.137, -0.539 N): where force-scaled sparsity acts
REFERENCE_LIGHT_FORCE = {"sim-bubble-nonlinear.json": (0.1870, -0.1183, -0.3500),
                         "sim-bubble-nonlinear-scaled.json": (0.1503, -0.1107, -0.4918),
                         "sim-bubble-prestressed.json": (0.1873, -0.1115, -0.3354),
                         "sim-bubble-prestressed-scaled.json": (0.1808, -0.1134, -0.5924),
                         "sim-bubble-equilibrium.json": (0.1881, -0.1330, -0.5362),
                         "sim-bubble-refit.json": (0.1871, -0.1296, -0.5813)}


def gain(table, rows=None) -> float:
    """Least-squares slope of estimated on true |F| through the origin (over ``rows``)."""
    magnitude, truth = np.linalg.norm(table.wrench[:, :3], axis=1), np.linalg.norm(table.truth, axis=1)
    if rows is not None:
        magnitude, truth = magnitude[rows], truth[rows]
    return float(magnitude @ truth / (truth @ truth))


@lru_cache(maxsize=None)
def held_out_table(name: str):
    calibration = Calibration.load(DATA / "calibrations" / name)
    recording = open_recording(HELD_OUT)
    return calibration, estimate_recording(recording, load_sensor(DATA / "sensors" / "sim-bubble.json"),
                                           calibration, progress=False)


@pytest.mark.parametrize("name", sorted(REFERENCE_PEAK_FORCE))
def test_a_shipped_calibration_reproduces_its_reference_estimate(name):
    calibration, table = held_out_table(name)
    assert calibration.membrane == ("linear" if name == "sim-bubble.json" else "nonlinear")
    assert calibration.rest_height_ratio == (0.97 if "prestressed" in name else None)
    assert f"--out data/calibrations/{name}" in calibration.command
    assert calibration.front_end_config().refit == ("support" if name == "sim-bubble-refit.json" else None)
    assert calibration.front_end["flow"]["full_resolution"] is True  # the flow refined to the 160 x 120 pixels
    assert table.valid.all()
    assert int(np.argmax(np.linalg.norm(table.truth, axis=1))) == PEAK_FRAME
    np.testing.assert_allclose(table.wrench[PEAK_FRAME, :3], REFERENCE_PEAK_FORCE[name], atol=2e-3)
    if name in REFERENCE_LIGHT_FORCE:
        np.testing.assert_allclose(table.wrench[LIGHT_FRAME, :3], REFERENCE_LIGHT_FORCE[name], atol=2e-3)


def test_the_nonlinear_calibration_halves_the_linear_error_on_the_held_out_presses():
    """Over the ten held-out presses (what ``tars demo`` pools): force-vector RMSE 9.4% of the peak
    |F| with the linear membrane, 5.3% with the nonlinear one (measured when shipped)."""
    errors = {}
    for name in ("sim-bubble.json", "sim-bubble-nonlinear.json"):
        calibration = Calibration.load(DATA / "calibrations" / name)
        description = load_sensor(DATA / "sensors" / "sim-bubble.json")
        tables = [estimate_recording(open_recording(directory), description, calibration, progress=False)
                  for directory in simulated_split(DATA / "recordings")[1]]
        pooled = pooled_errors(tables)
        errors[name] = pooled["vector_rmse_n"] / pooled["peak_n"]
    assert errors["sim-bubble-nonlinear.json"] <= 0.065
    assert errors["sim-bubble-nonlinear.json"] <= 0.6 * errors["sim-bubble.json"]


def test_the_nonlinear_calibration_reads_the_plotted_press_higher_than_the_linear_one():
    """`sim-box_edge-1`, the press ``tars demo`` plots: gain 0.60 linear, 0.80 nonlinear."""
    (_, linear), (_, nonlinear) = held_out_table("sim-bubble.json"), held_out_table("sim-bubble-nonlinear.json")
    assert gain(linear) < 0.7
    assert gain(nonlinear) > gain(linear) + 0.15


def test_force_scaled_sparsity_reads_the_light_frames_at_the_heavy_frames_gain():
    """The same nonlinear fit, lambda scaled to the previous frame's force below the fitting
    frames' median (0.92 N). On this press the whole nonlinear estimate reads low (gain 0.83 on
    the frames above 0.92 N); with the fixed lambda the lighter frames read lower still (0.76),
    with the scaled one at the heavy frames' gain (0.81, measured when shipped): the shrinkage
    no longer takes a larger share of a light press."""
    fixed_calibration, fixed = held_out_table("sim-bubble-nonlinear.json")
    scaled_calibration, scaled = held_out_table("sim-bubble-nonlinear-scaled.json")
    assert fixed_calibration.reference_force_n is None
    assert scaled_calibration.reference_force_n == pytest.approx(0.919, abs=1e-3)
    assert (scaled_calibration.stiffness, scaled_calibration.poisson, scaled_calibration.sparsity) == \
        (fixed_calibration.stiffness, fixed_calibration.poisson, fixed_calibration.sparsity)
    truth = np.linalg.norm(fixed.truth, axis=1)
    light = np.flatnonzero((truth > 0.05) & (truth < scaled_calibration.reference_force_n))
    heavy = np.flatnonzero(truth >= scaled_calibration.reference_force_n)
    assert len(light) >= 8 and len(heavy) >= 4
    assert gain(fixed, light) < 0.93 * gain(fixed, heavy)
    assert abs(gain(scaled, light) / gain(scaled, heavy) - 1.0) < 0.06
    assert gain(scaled, light) > gain(fixed, light) + 0.03
    assert abs(gain(scaled, heavy) - gain(fixed, heavy)) < 0.015
    fixed_errors, scaled_errors = pooled_errors([fixed]), pooled_errors([scaled])
    assert scaled_errors["vector_rmse_n"] <= 1.05 * fixed_errors["vector_rmse_n"]  # the noise let in stays small


def test_the_equilibrium_calibration_reads_exact_displacements_near_the_target():
    """Fed the simulator's own displacements of the ten held-out presses, on the simulator's mesh with
    the rest shape its reference pressure inflates from (`Calibration.membrane_model`), the camera-fitted
    equilibrium calibration reads 3.8% of the peak normal force (measured when refitted on 2026-12-25;
    2.8% before, when the stress-free dome's fit had one least-squares start and the force fit took
    E*t 737 N/m where it now takes 692). The issue's exact-displacement target, 3%, is met by the
    calibration on exact data (`bench/bubble_exact_calibration.py`); the pre-stressed file reads
    8.5% (the README's table)."""
    from calibration.bubble_estimates import model_only_errors

    calibration = Calibration.load(DATA / "calibrations" / "sim-bubble-equilibrium.json")
    errors = model_only_errors(simulated_split(DATA / "recordings")[1], calibration)
    assert errors["normal_rmse_n"] / errors["peak_normal_n"] < 0.042
    with pytest.raises(ValueError, match="reference_pressure_pa"):
        calibration.membrane_model(np.zeros((3, 3)), np.array([[0, 1, 2]]))


def test_the_solve_method_a_calibration_records_reaches_every_frame_and_keeps_its_forces():
    """``front_end.solve_method`` (`tactile.bubble.FrontEndConfig`): the sensor solves each frame's
    group-sparse estimate with it. On the held-out press every contact frame of the equilibrium
    file is then solved by the active-set Newton (both of the nonlinear model's solves), and the
    forces are ADMM's to within the shared duality-gap certificate (measured: 3.3e-3 N of a
    1.16 N peak)."""
    name = "sim-bubble-equilibrium.json"
    calibration, admm = held_out_table(name)
    assert calibration.front_end_config().solve_method == "admm"  # older files: the default
    active = dataclasses.replace(calibration, front_end={**calibration.front_end, "solve_method": "active-set"})
    assert active.front_end_config().solve_method == "active-set"
    recording = open_recording(HELD_OUT)
    sensor = active.calibrated_sensor(recording, load_sensor(DATA / "sensors" / "sim-bubble.json"))
    description = sensor.description
    pressures = description.pressure_pa(recording.column(description.pressure_column))
    methods = set()
    for row in range(PEAK_FRAME + 1):
        frame = recording.frames[row]
        estimate = sensor.process(recording.color(frame), recording.depth(frame, description.depth_unit_m),
                                  float(pressures[row])).estimate
        np.testing.assert_allclose(estimate.net_force, admm.wrench[row, :3], atol=5e-3)
        methods |= {estimate.solve.method, estimate.linearised.method}
    assert "active-set" in methods and "admm" not in methods
    bad = dataclasses.replace(calibration, front_end={**calibration.front_end, "solve_method": "newton"})
    with pytest.raises(ValueError, match="front_end.solve_method: expected one of"):
        bad.front_end_config()


def test_the_refit_file_reads_the_plotted_press_near_its_size_and_the_refit_is_what_does_it():
    """`sim-box_edge-1` (the press ``tars demo`` plots) through the support-refit file: gain 0.92,
    and 0.94 on its light frames (below the reference force), against the equilibrium file's 0.79
    and 0.82, of which the refit is most: the same parameters streamed without it read 0.83 and
    0.85 (measured when shipped)."""
    calibration, refitted = held_out_table("sim-bubble-refit.json")
    _, equilibrium = held_out_table("sim-bubble-equilibrium.json")
    plain = dataclasses.replace(calibration, front_end={**calibration.front_end, "refit": None})
    unrefitted = estimate_recording(open_recording(HELD_OUT), load_sensor(DATA / "sensors" / "sim-bubble.json"),
                                    plain, progress=False)
    truth = np.linalg.norm(refitted.truth, axis=1)
    light = np.flatnonzero((truth > 0.05) & (truth < calibration.reference_force_n))
    assert len(light) >= 8
    assert gain(refitted) > 0.9 and gain(refitted, light) > 0.9
    assert gain(refitted) > gain(unrefitted) + 0.06 and gain(refitted, light) > gain(unrefitted, light) + 0.06
    assert gain(unrefitted) > gain(equilibrium)  # the stiffer E*t the refit's fit chose (737 against 692 N/m)
    plain_file = Calibration.load(DATA / "calibrations" / "sim-bubble-equilibrium.json")
    assert calibration.stiffness > 1.05 * plain_file.stiffness


def test_the_refit_file_reads_exact_displacements_near_the_target():
    """The ten held-out presses' exact displacements (as the equilibrium file's test above) through
    the support-refit file, the refit included (`model_only_errors` uses the file's): 3.2% of the
    peak normal force against the equilibrium file's 3.8% (measured when shipped; target 3%). Its
    parameters without the refit read them at 2.8%: on exact data the refit trades normal force for
    shear (3.9% against 4.7% of the peak shear), the vector error the same."""
    from calibration.bubble_estimates import model_only_errors

    calibration = Calibration.load(DATA / "calibrations" / "sim-bubble-refit.json")
    held_out = simulated_split(DATA / "recordings")[1]
    refitted = model_only_errors(held_out, calibration)
    plain = model_only_errors(held_out, dataclasses.replace(calibration,
                                                            front_end={**calibration.front_end, "refit": None}))
    normal = {name: e["normal_rmse_n"] / e["peak_normal_n"] for name, e in (("refit", refitted), ("plain", plain))}
    shear = {name: e["shear_rmse_n"] / e["peak_shear_n"] for name, e in (("refit", refitted), ("plain", plain))}
    assert normal["refit"] < 0.034 and normal["plain"] < 0.03
    assert normal["refit"] > normal["plain"] + 0.003 and shear["refit"] < shear["plain"] - 0.005


def test_the_calibrate_summary_names_the_refit():
    """`tars calibrate`'s printed summary says when a file refits its estimates."""
    from calibration.commands import format_calibration

    refitted = format_calibration(Calibration.load(DATA / "calibrations" / "sim-bubble-refit.json"))
    plain = format_calibration(Calibration.load(DATA / "calibrations" / "sim-bubble-equilibrium.json"))
    assert "refit: each frame's group-sparse estimate refitted on its support (" in refitted
    assert "refit:" not in plain

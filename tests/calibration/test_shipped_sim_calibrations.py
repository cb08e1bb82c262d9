"""The shipped simulated-bubble calibrations on a press they were not fitted on.

`sim-box_edge-1` is the held-out press ``tars demo`` plots: its light frames are where the
linear membrane reads low. The files were fitted on 4 frames of the first press of each
indenter (the commands are recorded in them); `sim-bubble-nonlinear-scaled.json` is the nonlinear
fit with force-scaled sparsity (`tactile.bubble.sensor`), `sim-bubble-prestressed.json` the nonlinear
fit over rest shapes (`CalibrationConfig.rest_height_ratios`), `sim-bubble-prestressed-scaled.json` that
fit with force-scaled sparsity.
"""

from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from calibration.bubble import Calibration
from calibration.bubble_estimates import estimate_recording, pooled_errors
from tactile.bubble import load_sensor, open_recording

DATA = Path(__file__).resolve().parents[2] / "data"
HELD_OUT = DATA / "recordings" / "sim-box_edge-1"
PEAK_FRAME = 9  # the frame of the largest true |F| in HELD_OUT
# Net force (N, mesh frame) at PEAK_FRAME, as the shipped files gave it when they were made
# (true: -0.032, 0.307, -1.121 N).
REFERENCE_PEAK_FORCE = {"sim-bubble.json": (0.0039, 0.1207, -0.7186),
                        "sim-bubble-nonlinear.json": (-0.0677, 0.2217, -1.0536),
                        "sim-bubble-nonlinear-scaled.json": (-0.0679, 0.2218, -1.0534),
                        "sim-bubble-prestressed.json": (-0.0565, 0.2468, -0.9602),
                        "sim-bubble-prestressed-scaled.json": (-0.0566, 0.2460, -0.9603)}
LIGHT_FRAME = 4  # a press-in frame, true |F| 0.60 N (0.235, -0.137, -0.539 N): where force-scaled sparsity acts
REFERENCE_LIGHT_FORCE = {"sim-bubble-nonlinear.json": (0.1183, -0.0952, -0.4169),
                         "sim-bubble-nonlinear-scaled.json": (0.1332, -0.0836, -0.6496),
                         "sim-bubble-prestressed.json": (0.1017, -0.1001, -0.4043),
                         "sim-bubble-prestressed-scaled.json": (0.1404, -0.0899, -0.7128)}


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
    assert table.valid.all()
    assert int(np.argmax(np.linalg.norm(table.truth, axis=1))) == PEAK_FRAME
    np.testing.assert_allclose(table.wrench[PEAK_FRAME, :3], REFERENCE_PEAK_FORCE[name], atol=2e-3)
    if name in REFERENCE_LIGHT_FORCE:
        np.testing.assert_allclose(table.wrench[LIGHT_FRAME, :3], REFERENCE_LIGHT_FORCE[name], atol=2e-3)


def test_the_nonlinear_calibration_reads_the_held_out_press_at_its_size():
    """Linear 23% of the peak |F| on this press; nonlinear 9% (measured when shipped)."""
    errors = {}
    for name in ("sim-bubble.json", "sim-bubble-nonlinear.json"):
        _, table = held_out_table(name)
        table_errors = pooled_errors([table])
        errors[name] = table_errors["vector_rmse_n"] / table_errors["peak_n"]
        errors[name, "gain"] = gain(table)
    assert errors["sim-bubble-nonlinear.json"] <= 0.12
    assert errors["sim-bubble-nonlinear.json"] <= 0.5 * errors["sim-bubble.json"]
    assert 0.85 <= errors["sim-bubble-nonlinear.json", "gain"] <= 1.15
    assert errors["sim-bubble.json", "gain"] < 0.85  # the linear membrane's low reading, as the demo plots it


def test_force_scaled_sparsity_reads_the_light_frames_at_their_size():
    """The same nonlinear fit, lambda scaled to the previous frame's force below the fitting
    frames' median (0.92 N): the frames lighter than that read at 0.876 of their size with the
    fixed lambda and 0.956 with the scaled one (measured when shipped), the heavier ones as before."""
    fixed_calibration, fixed = held_out_table("sim-bubble-nonlinear.json")
    scaled_calibration, scaled = held_out_table("sim-bubble-nonlinear-scaled.json")
    assert fixed_calibration.reference_force_n is None
    assert scaled_calibration.reference_force_n == pytest.approx(0.919, abs=1e-3)
    assert (scaled_calibration.stiffness, scaled_calibration.poisson, scaled_calibration.sparsity) == \
        (fixed_calibration.stiffness, fixed_calibration.poisson, fixed_calibration.sparsity)
    truth = np.linalg.norm(fixed.truth, axis=1)
    light = np.flatnonzero((truth > 0.05) & (truth < scaled_calibration.reference_force_n))
    assert len(light) >= 8
    assert gain(fixed, light) < 0.9
    assert abs(gain(scaled, light) - 1.0) < 0.06
    assert abs(gain(scaled) - 1.0) < abs(gain(fixed) - 1.0) - 0.02
    heavy = np.flatnonzero(truth >= scaled_calibration.reference_force_n)
    assert len(heavy) >= 4 and abs(gain(scaled, heavy) - gain(fixed, heavy)) < 0.01
    fixed_errors, scaled_errors = pooled_errors([fixed]), pooled_errors([scaled])
    assert scaled_errors["vector_rmse_n"] <= 1.05 * fixed_errors["vector_rmse_n"]  # the noise let in stays small

"""The shipped simulated-bubble calibrations on a press they were not fitted on.

`sim-box_edge-1` is the held-out press ``tars demo`` plots: its light frames are where the
linear membrane reads low. Both files were fitted on 4 frames of the first press of each
indenter (the commands are recorded in them).
"""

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
                        "sim-bubble-nonlinear.json": (-0.0677, 0.2217, -1.0536)}


def held_out_table(name: str):
    calibration = Calibration.load(DATA / "calibrations" / name)
    recording = open_recording(HELD_OUT)
    return calibration, estimate_recording(recording, load_sensor(DATA / "sensors" / "sim-bubble.json"),
                                           calibration, progress=False)


@pytest.mark.parametrize("name", sorted(REFERENCE_PEAK_FORCE))
def test_a_shipped_calibration_reproduces_its_reference_estimate(name):
    calibration, table = held_out_table(name)
    assert calibration.membrane == ("nonlinear" if "nonlinear" in name else "linear")
    assert f"--out data/calibrations/{name}" in calibration.command
    assert table.valid.all()
    assert int(np.argmax(np.linalg.norm(table.truth, axis=1))) == PEAK_FRAME
    np.testing.assert_allclose(table.wrench[PEAK_FRAME, :3], REFERENCE_PEAK_FORCE[name], atol=2e-3)


def test_the_nonlinear_calibration_reads_the_held_out_press_at_its_size():
    """Linear 23% of the peak |F| on this press; nonlinear 9% (measured when shipped)."""
    errors = {}
    for name in REFERENCE_PEAK_FORCE:
        _, table = held_out_table(name)
        table_errors = pooled_errors([table])
        errors[name] = table_errors["vector_rmse_n"] / table_errors["peak_n"]
        magnitude, truth = np.linalg.norm(table.wrench[:, :3], axis=1), np.linalg.norm(table.truth, axis=1)
        errors[name, "gain"] = float(magnitude @ truth / (truth @ truth))
    assert errors["sim-bubble-nonlinear.json"] <= 0.12
    assert errors["sim-bubble-nonlinear.json"] <= 0.5 * errors["sim-bubble.json"]
    assert 0.85 <= errors["sim-bubble-nonlinear.json", "gain"] <= 1.15
    assert errors["sim-bubble.json", "gain"] < 0.85  # the linear membrane's low reading, as the demo plots it

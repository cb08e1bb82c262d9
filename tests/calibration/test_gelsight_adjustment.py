"""The GelSight linear adjustment: the affine fit, its files, and a light import."""

import json
import subprocess
import sys

import numpy as np
import pytest

from calibration.gelsight_adjustment import fit_adjustment
from tactile.gelsight.adjustment import GelSightAdjustment, load_adjustment, save_adjustment


def known_map(rng):
    matrix = np.eye(6) + 0.2 * rng.normal(size=(6, 6))
    bias = rng.normal(size=6) * [0.1, 0.1, 0.3, 1e-3, 1e-3, 1e-3]
    return matrix, bias


def test_fit_recovers_a_known_affine_map():
    rng = np.random.default_rng(0)
    matrix, bias = known_map(rng)
    predicted = rng.normal(size=(50, 6)) * [1, 1, 3, 0.01, 0.01, 0.01]
    adjustment = fit_adjustment(predicted, predicted @ matrix.T + bias)
    np.testing.assert_allclose(adjustment.matrix, matrix, atol=1e-9)
    np.testing.assert_allclose(adjustment.bias, bias, atol=1e-12)


def test_fit_with_noise_converges_at_the_least_squares_rate():
    # The coefficient error of least squares falls as 1/sqrt(N): 100x the samples, ~10x smaller.
    rng = np.random.default_rng(1)
    matrix, bias = known_map(rng)
    errors = []
    for n in (200, 20000):
        predicted = rng.normal(size=(n, 6))
        target = predicted @ matrix.T + bias + 0.05 * rng.normal(size=(n, 6))
        errors.append(np.abs(fit_adjustment(predicted, target).matrix - matrix).max())
    assert 4 < errors[0] / errors[1] < 25


def test_apply_one_or_many_and_identity():
    rng = np.random.default_rng(2)
    adjustment = GelSightAdjustment(*known_map(rng))
    rows = rng.normal(size=(4, 6))
    np.testing.assert_allclose(adjustment.apply(rows)[1], adjustment.apply(rows[1]))
    np.testing.assert_array_equal(GelSightAdjustment.identity().apply(rows), rows)


def test_save_load_round_trip_and_corrupt_files(tmp_path):
    adjustment = GelSightAdjustment(*known_map(np.random.default_rng(3)))
    path = save_adjustment(tmp_path / "adj.json", adjustment, {"samples": 10})
    loaded = load_adjustment(path)
    np.testing.assert_array_equal(loaded.matrix, adjustment.matrix)
    np.testing.assert_array_equal(loaded.bias, adjustment.bias)
    assert json.loads(path.read_text())["format_version"] == 1
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ValueError, match="adjustment: .* not valid JSON"):
        load_adjustment(tmp_path / "bad.json")
    (tmp_path / "foreign.json").write_text(json.dumps({"kind": "bubble", "format_version": 1}))
    with pytest.raises(ValueError, match="adjustment"):
        load_adjustment(tmp_path / "foreign.json")
    with pytest.raises(ValueError, match="no file"):
        load_adjustment(tmp_path / "absent.json")


def test_bad_inputs_name_the_argument():
    with pytest.raises(ValueError, match="predicted: expected shape"):
        fit_adjustment(np.zeros((10, 5)), np.zeros((10, 6)))
    with pytest.raises(ValueError, match="target: expected 10 rows"):
        fit_adjustment(np.zeros((10, 6)), np.zeros((9, 6)))
    with pytest.raises(ValueError, match="at least 7"):
        fit_adjustment(np.zeros((3, 6)), np.zeros((3, 6)))
    with pytest.raises(ValueError, match="target: expected finite"):
        fit_adjustment(np.zeros((10, 6)), np.full((10, 6), np.nan))
    with pytest.raises(ValueError, match="matrix"):
        GelSightAdjustment(np.eye(5), np.zeros(6))


def test_import_is_light():
    code = ("import sys, calibration.gelsight_adjustment; "
            "print(sorted(m for m in ('torch', 'mujoco', 'cv2') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"

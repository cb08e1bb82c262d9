"""The wrench CNN: checkpoint files, the shipped checkpoint's stored reference output, the pipeline."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from tactile.gelsight.network import NetworkConfig, WrenchCNN, load_checkpoint, save_checkpoint
from tactile.gelsight.pipeline import DEFAULT_ADJUSTMENT, DEFAULT_CHECKPOINT, GelSightPipeline
from tactile.gelsight.reference import reference_inputs

DATA = Path(__file__).resolve().parents[2] / "data" / "gelsight"


def random_pair(rng, n=2):
    return (rng.integers(0, 256, (n, 240, 320, 3), dtype=np.uint8),
            rng.integers(0, 256, (n, 240, 320, 3), dtype=np.uint8))


def test_checkpoint_round_trip(tmp_path):
    torch.manual_seed(0)
    model = WrenchCNN(NetworkConfig(channels=(4, 8), hidden=8))
    model.label_std.fill_(2.0)
    path = save_checkpoint(tmp_path / "m.pt", model, {"note": "test"})
    loaded, metadata = load_checkpoint(path)
    images, references = random_pair(np.random.default_rng(0))
    np.testing.assert_array_equal(loaded.predict(images, references), model.predict(images, references))
    assert metadata == {"note": "test"}


def test_corrupt_or_foreign_checkpoints_are_rejected(tmp_path):
    (tmp_path / "garbage.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match="checkpoint: .* not a readable"):
        load_checkpoint(tmp_path / "garbage.pt")
    torch.save({"kind": "something else", "format_version": 1}, tmp_path / "foreign.pt")
    with pytest.raises(ValueError, match="checkpoint: .* not a gelsight_wrench_cnn"):
        load_checkpoint(tmp_path / "foreign.pt")
    with pytest.raises(ValueError, match="checkpoint: no file"):
        load_checkpoint(tmp_path / "absent.pt")
    model = WrenchCNN(NetworkConfig(channels=(4, 8), hidden=8))
    path = save_checkpoint(tmp_path / "m.pt", model, {})
    payload = torch.load(path, weights_only=True)
    payload["network"]["hidden"] = 9
    torch.save(payload, path)
    with pytest.raises(ValueError, match="do not match"):
        load_checkpoint(path)


def test_shipped_checkpoint_reproduces_its_reference_output():
    # Regenerate with `python -m tactile.gelsight.reference`. The inputs are re-rendered from
    # the MuJoCo presses, so tiny float differences (BLAS threads, library versions) can
    # reach the outputs: 1% of the label spread per axis is far below the model's error.
    stored = json.loads((DATA / "reference_output.json").read_text())
    images, references, wrenches = reference_inputs()
    np.testing.assert_allclose(wrenches, stored["simulator_wrench"], rtol=1e-3, atol=1e-5)
    model, metadata = load_checkpoint(DEFAULT_CHECKPOINT)
    tolerance = 0.01 * model.label_std.numpy()
    deviation = np.abs(model.predict(images, references) - np.asarray(stored["cnn_output"]))
    assert np.all(deviation <= tolerance), deviation / tolerance
    assert "tars train gelsight" in metadata["command"]


def test_shipped_pipeline_reads_a_press():
    images, references, wrenches = reference_inputs()
    pipeline = GelSightPipeline.from_files(DEFAULT_CHECKPOINT, DEFAULT_ADJUSTMENT)
    reading = pipeline.read(images[0], references[0], np.random.default_rng(0), timestamp=2.0)
    assert reading.sensor == "gelsight_mini" and reading.in_contact and reading.timestamp == 2.0
    assert len(reading.points) == 64 and pipeline.geometry.contains(reading.points).all()
    # A straight 3 N press: the estimate must point into the gel with roughly the right size.
    assert reading.wrench[2] == pytest.approx(wrenches[0][2], rel=0.3)
    assert np.abs(reading.wrench[:2]).max() < 0.3
    with pytest.raises(ValueError, match="reference: missing"):
        pipeline.read(images[0], None, np.random.default_rng(0))

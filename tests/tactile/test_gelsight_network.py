"""The wrench CNN: checkpoint files, the shipped checkpoint's stored reference output, the pipeline."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from tactile.gelsight.network import DIFFERENCE_SCALE, HEIGHT_SCALE, NetworkConfig, WrenchCNN, load_checkpoint, preprocess, save_checkpoint
from tactile.gelsight.contact import binned_surface_height
from tactile.gelsight.pipeline import DEFAULT_ADJUSTMENT, DEFAULT_CHECKPOINT, GelSightPipeline
from tactile.gelsight.reference import reference_inputs
from tactile.gelsight.training import TrainConfig, press_weights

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


def test_format_1_checkpoints_load_without_the_height_channel_and_unknown_formats_are_refused(tmp_path):
    torch.manual_seed(0)
    old = WrenchCNN(NetworkConfig(channels=(4, 8), hidden=8, height_channel=False))
    path = save_checkpoint(tmp_path / "old.pt", old, {})
    payload = torch.load(path, weights_only=True)
    payload["format_version"] = 1
    del payload["network"]["height_channel"]  # format 1 had no such field
    torch.save(payload, path)
    loaded, _ = load_checkpoint(path)
    assert not loaded.config.height_channel and loaded.config.input_channels == 3
    images, references = random_pair(np.random.default_rng(1))
    np.testing.assert_array_equal(loaded.predict(images, references), old.predict(images, references))
    payload["format_version"] = 3
    torch.save(payload, path)
    with pytest.raises(ValueError, match="has format 3; this code reads formats 1, 2"):
        load_checkpoint(path)


def test_preprocess_adds_the_reconstructed_height_as_a_fourth_channel():
    images, references, _ = reference_inputs()
    plain, full = preprocess(images, references, height=False), preprocess(images, references)
    assert plain.shape == (3, 3, 120, 160) and full.shape == (3, 4, 120, 160)
    np.testing.assert_array_equal(full[:, :3].numpy(), plain.numpy())
    # the colour channels: 2 x 2 block means of the difference, scaled
    difference = images.astype(np.float64) - references.astype(np.float64)
    blocks = difference.reshape(3, 120, 2, 160, 2, 3).mean(axis=(2, 4)).transpose(0, 3, 1, 2)
    np.testing.assert_allclose(plain.numpy(), blocks * DIFFERENCE_SCALE, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(full[0, 3].numpy(), HEIGHT_SCALE * binned_surface_height(images[0], references[0]))
    # the 3 N sphere press: a bump of order one at the press, the untouched gel near 0
    relief = full[0, 3].numpy()
    assert 0.3 < relief.max() < 5 and abs(np.median(relief)) < 0.05
    assert preprocess(references[:1], references[:1])[0, 3].abs().max() < 1e-4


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


@pytest.mark.parametrize("threshold", [None, 12.0])
def test_pipeline_shares_the_gel_height_without_changing_the_reading(threshold):
    # The pipeline reconstructs the gel height once for the detector and the CNN (also with a
    # detector whose mask settings differ from the defaults); the reading must equal the
    # detector's and the CNN's own, each reconstructing it by itself.
    from dataclasses import replace

    from tactile.gelsight.contact import ContactConfig, contact_mask, mask_points

    contact = ContactConfig() if threshold is None else replace(ContactConfig(), threshold=threshold)
    images, references, _ = reference_inputs()
    pipeline = GelSightPipeline.from_files(DEFAULT_CHECKPOINT, DEFAULT_ADJUSTMENT, contact=contact)
    for image, reference in zip(images, references):
        reading = pipeline.read(image, reference, np.random.default_rng(1))
        mask = contact_mask(image, reference, config=contact)
        assert mask.any()
        np.testing.assert_array_equal(reading.points, mask_points(mask, pipeline.geometry, 64, np.random.default_rng(1)))
        alone = pipeline.adjustment.apply(pipeline.model.predict(image[None], reference[None])[0])
        np.testing.assert_allclose(reading.wrench, alone, rtol=1e-6, atol=1e-9)


def test_a_prepared_pair_of_other_images_is_refused():
    from tactile.gelsight.contact import contact_mask, prepare_pair

    images, references, _ = reference_inputs()
    small = prepare_pair(images[0][:120, :160], references[0][:120, :160])
    with pytest.raises(ValueError, match="prepared"):
        contact_mask(images[0], references[0], prepared=small)


def test_weighted_loss_reduces_to_the_plain_loss_and_weighs_the_axes():
    torch.manual_seed(0)
    model = WrenchCNN(NetworkConfig(channels=(4, 8), hidden=8))
    x, wrenches = torch.randn(3, 4, 120, 160), torch.randn(3, 6)
    plain = model.loss(x, wrenches)
    assert torch.allclose(model.loss(x, wrenches, torch.full((6,), 3.0)), plain)
    squared = ((model(x) - wrenches) ** 2).mean(0)
    weights = torch.tensor([1.0, 1.0, 8.0, 1.0, 1.0, 1.0])
    assert torch.allclose(model.loss(x, wrenches, weights), (squared * weights).sum() / weights.sum())


def test_press_weights_are_relative_and_scaled_to_a_mean_of_one():
    # |F| of 1, 4 and 8 N with a 2 N floor: weights in the ratio 1/4 : 1/16 : 1/64, mean 1; the
    # validation split reuses the training scale; a floor of 0 weighs every press alike.
    wrenches = torch.tensor([[0.6, 0.8, 0.0, 1, 1, 1], [0.0, 0.0, -4.0, 0, 0, 0], [0.0, 4.8, -6.4, 0, 0, 0]])
    weights, scale = press_weights(wrenches, 2.0)
    expected = torch.tensor([1 / 4, 1 / 16, 1 / 64])
    assert torch.allclose(weights, expected / expected.mean())
    assert torch.allclose(press_weights(wrenches[1:], 2.0, scale)[0], weights[1:])
    assert torch.equal(press_weights(wrenches, 0.0)[0], torch.ones(3))
    torch.manual_seed(0)
    model = WrenchCNN(NetworkConfig(channels=(4, 8), hidden=8))
    x = torch.randn(3, 4, 120, 160)
    squared = ((model(x) - wrenches) ** 2).mean(1)
    assert torch.allclose(model.loss(x, wrenches, press_weights=weights), (squared * weights).mean())
    with pytest.raises(ValueError, match="relative_loss_floor: expected a finite force >= 0 N"):
        TrainConfig(relative_loss_floor=-1.0)

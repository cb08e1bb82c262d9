"""Fixtures of the fault suite: a toy GelSight dataset and a model trained on it, made once."""

import pytest

from fault_helpers import DATA, SIM_RECORDING, estimate_args, snapshot


@pytest.fixture(scope="session")
def gelsight_dataset(tmp_path_factory):
    """A 12-press GelSight dataset (the toy size of the command tests), written by `dataset.save`."""
    from tactile.gelsight import dataset
    from tactile.gelsight.optics import OpticalConfig
    from tactile.sim.gelsight_press import PRESS_PAD

    config = dataset.DatasetConfig(samples=12, seed=5)
    directory = tmp_path_factory.mktemp("gelsight") / "data"
    return dataset.save(directory, dataset.generate(config, progress=False), config, PRESS_PAD, OpticalConfig())


@pytest.fixture(scope="session", autouse=True)
def shipped_data_unchanged():
    """Nothing in the fault suite may change a shipped file (data/: checkpoints, calibrations, recordings)."""
    before = snapshot(DATA)
    yield
    assert snapshot(DATA) == before, "a fault test changed the shipped data/"


@pytest.fixture(scope="session")
def clean_estimate(tmp_path_factory):
    """The output folder of `tars estimate` on the undamaged simulated press (read it, do not change it)."""
    from policy.cli import main

    out = tmp_path_factory.mktemp("clean") / "out"
    assert main([str(a) for a in estimate_args(SIM_RECORDING, out)]) == 0
    return out

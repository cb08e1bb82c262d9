"""The taxel gel's force law on a height map (`tactile.sim.gel_law`): against a brute-force sum
over taxels, against the simulated taxel presses the wrench CNN learnt from, and the indentation
it gives a known force."""

import numpy as np
import pytest

from tactile.gelsight.dataset import DatasetConfig, generate
from tactile.sim.gel_law import TaxelGelLaw
from tactile.sim.gelsight_pad import GelSightPadConfig
from tactile.sim.gelsight_press import PRESS_PAD, PressConfig

LAW = TaxelGelLaw.of_pad(PRESS_PAD, PressConfig().mass)
PITCH = 0.5e-3  # m


def brute_force(law: TaxelGelLaw, depths: np.ndarray, pitch: float) -> float:
    """N: every cell's taxel pressed by the deepest point of the surface over its spherical top."""
    rows, columns = np.indices(depths.shape)
    total = 0.0
    for r, c in zip(rows.ravel(), columns.ravel()):
        distance = pitch * np.hypot(rows - r, columns - c)
        inside = (distance <= law.taxel_radius) & np.isfinite(depths)
        if inside.any():
            sag = law.taxel_radius - np.sqrt(law.taxel_radius**2 - distance[inside] ** 2)
            total += max(0.0, float(np.max(depths[inside] - sag)))
    return law.stiffness * pitch**2 * total


def sphere_surface(radius: float, depth: float, shape=(24, 32), pitch=PITCH) -> np.ndarray:
    """(R, C) m below the gel plane of a sphere's lower cap pressed ``depth`` in at the centre
    (-inf where the sphere is not over the cell)."""
    rows, columns = np.indices(shape)
    r2 = (pitch * (rows - shape[0] / 2)) ** 2 + (pitch * (columns - shape[1] / 2)) ** 2
    return np.where(r2 < radius**2, depth - radius + np.sqrt(np.maximum(radius**2 - r2, 0.0)), -np.inf)


def test_the_nominal_law_is_the_taxel_springs():
    # 0.02 kg * 3000 s^-2 / (1 - 0.01) per taxel, over a 0.5 mm pitch: 2.42e8 N/m^3.
    assert LAW.stiffness == pytest.approx(0.02 * 3000 / 0.99 / 0.5e-3**2)
    assert LAW.taxel_radius == PRESS_PAD.taxel_radius
    with pytest.raises(ValueError, match="taxel gel"):
        TaxelGelLaw.of_pad(GelSightPadConfig(gel_model="box"), 0.02)
    with pytest.raises(ValueError, match="mass"):
        TaxelGelLaw.of_pad(PRESS_PAD, -1.0)
    with pytest.raises(ValueError, match="stiffness"):
        TaxelGelLaw(stiffness=0.0, taxel_radius=1e-3)
    with pytest.raises(ValueError, match="constant impedance"):  # k / (1 - d) holds only at a fixed d
        TaxelGelLaw.of_pad(GelSightPadConfig(gel_model="taxels", taxel_solimp=(0.01, 0.5, 0.001, 0.5, 2.0)), 0.02)


@pytest.mark.parametrize("depth", [0.2e-3, 0.8e-3])
def test_the_dilation_is_the_taxels_pressed_one_by_one(depth):
    surface = sphere_surface(4e-3, depth)
    assert LAW.force(surface, PITCH) == pytest.approx(brute_force(LAW, surface, PITCH), rel=1e-12)
    # A flat face: wider than its footprint, since the taxels just outside its rim are pressed
    # by its edge (about sqrt(2 R d) beyond it), as in the simulated taxel gel.
    face = np.full((24, 32), -np.inf)
    face[8:16, 10:22] = depth
    footprint = LAW.stiffness * depth * face[np.isfinite(face)].size * PITCH**2
    assert LAW.force(face, PITCH) == pytest.approx(brute_force(LAW, face, PITCH), rel=1e-12)
    assert LAW.force(face, PITCH) > footprint


def test_the_law_gives_the_taxel_presses_normal_force():
    # Simulated presses on the taxel gel (the CNN's training pad), sphere to textured faces,
    # 0.3-6 N: the law from the ray-cast height map alone, with the nominal stiffness and no
    # fitted parameter, against the simulator's normal force. Measured here: 6.2% of the range,
    # median ratio 1.005; the indented volume times the same stiffness: 38% (the rim load is
    # what it misses). On 150 presses of seed 11: 6.6% and 23%.
    arrays = generate(DatasetConfig(samples=24, seed=5), PRESS_PAD, progress=False)
    pitch = PRESS_PAD.geometry.ray_stride * PRESS_PAD.geometry.metres_per_pixel
    force = -arrays["wrenches"][:, 2]
    law = np.array([LAW.force(np.where(h > 0, h, -np.inf), pitch) for h in arrays["height_maps"].astype(float)])
    volume = LAW.stiffness * pitch**2 * arrays["height_maps"].astype(float).sum(axis=(1, 2))
    spread = np.ptp(force)
    assert np.sqrt(np.mean((law - force) ** 2)) < 0.10 * spread
    assert np.sqrt(np.mean((volume - force) ** 2)) > 1.5 * np.sqrt(np.mean((law - force) ** 2))
    assert 0.9 < np.median(law / force) < 1.1


@pytest.mark.parametrize("force", [0.3, 2.0, 12.0])
def test_the_indentation_carries_the_force_asked_for(force):
    surface = sphere_surface(8e-3, 0.5e-3)
    surface[surface < -1.5e-3] = -np.inf  # seen only up to 1.5 mm above the gel, as the rays do
    indented = LAW.indentation_for_force(surface, force, PITCH)
    assert np.all(indented >= 0)
    assert brute_force(LAW, np.where(indented > 0, indented, -np.inf), PITCH) == pytest.approx(force, rel=1e-9)
    # The surface moved as a whole: one offset wherever the sphere is in.
    inside = indented > 0
    offsets = indented[inside] - surface[inside]
    np.testing.assert_allclose(offsets, offsets[0], atol=1e-15)
    # A firmer press shows a deeper and wider contact.
    deeper = LAW.indentation_for_force(surface, 2 * force, PITCH)
    assert deeper.max() > indented.max() and (deeper > 0).sum() >= inside.sum()


def test_nothing_pressed_shows_nothing():
    surface = sphere_surface(8e-3, 0.5e-3)
    assert not LAW.indentation_for_force(surface, 0.0, PITCH).any()
    assert not LAW.indentation_for_force(surface, -1.0, PITCH).any()
    assert not LAW.indentation_for_force(np.full((4, 4), -np.inf), 3.0, PITCH).any()
    with pytest.raises(ValueError, match="normal_force"):
        LAW.indentation_for_force(surface, np.nan, PITCH)
    with pytest.raises(ValueError, match="pitch"):
        LAW.force(surface, 0.0)
    with pytest.raises(ValueError, match=r"depths: expected an \(R, C\) array.*shape \(4,\)"):
        LAW.spread(np.zeros(4), PITCH)
    with pytest.raises(ValueError, match="depths: .*NaN"):
        LAW.indentation_for_force(np.full((4, 4), np.nan), 1.0, PITCH)

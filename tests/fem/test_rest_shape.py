"""The stress-free shape found from an inflated one (`fem.rest_shape`, `BubbleModel(inflated_rest=True)`):
a known rest shape inflated and recovered, the reference left in equilibrium, the model rebuilt
for new parameters."""

import json
from pathlib import Path

import numpy as np
import pytest

from fem import BubbleModel, elliptic_dome, geometry
from fem.nonlinear import NonlinearMembrane, solve_equilibrium
from fem.rest_shape import RestShapeError, inflated_rest_shape

STIFFNESS = 800.0  # N/m, E * t
POISSON = 0.4
GAUGE = 1500.0  # Pa
SIMULATED_PRESS = Path(__file__).resolve().parents[2] / "data" / "recordings" / "sim-sphere-0" / "ground_truth.npz"


@pytest.fixture(scope="module")
def inflated():
    """A lowered dome (the known rest shape), and its inflation at GAUGE: (rest, reference, triangles, rim)."""
    vertices, triangles, rim = elliptic_dome(120)
    rest = geometry.lowered_dome(vertices, rim, 0.9)
    fixed = np.zeros(len(rest), dtype=bool)
    fixed[rim] = True
    free = np.flatnonzero(np.repeat(~fixed, 3))
    solved = solve_equilibrium(NonlinearMembrane.build(rest, triangles, rim, STIFFNESS, POISSON),
                               np.zeros_like(rest), GAUGE, free)
    assert solved.converged
    return rest, rest + solved.displacements, triangles, rim


def test_the_rest_shape_of_an_inflation_is_recovered(inflated):
    rest, reference, triangles, rim = inflated
    assert np.abs(reference - rest).max() > 1e-3  # the inflation moved it by millimetres
    found = inflated_rest_shape(reference, triangles, rim, STIFFNESS, POISSON, GAUGE)
    assert found.imbalance <= 1e-9 and found.steps <= 10  # Newton: a few quadratic steps
    assert np.abs(found.vertices - rest).max() < 1e-7  # m: a tenth of a micrometre, against millimetres of inflation
    np.testing.assert_array_equal(found.vertices[rim], reference[rim])


def test_a_stiffer_membrane_was_inflated_from_closer_to_its_reference(inflated):
    # The same reference and pressure stretch a stiffer membrane less: its rest shape is nearer.
    _, reference, triangles, rim = inflated
    soft = inflated_rest_shape(reference, triangles, rim, STIFFNESS, POISSON, GAUGE).vertices
    stiff = inflated_rest_shape(reference, triangles, rim, 2 * STIFFNESS, POISSON, GAUGE).vertices
    assert np.abs(stiff - reference).max() < 0.7 * np.abs(soft - reference).max()


def test_the_inflated_rest_leaves_the_reference_in_equilibrium(inflated):
    _, reference, triangles, rim = inflated
    model = BubbleModel(reference, triangles, rim, stiffness=STIFFNESS, poisson=POISSON, membrane="nonlinear",
                        reference_gauge=GAUGE, inflated_rest=True)
    lowered = BubbleModel(reference, triangles, rim, stiffness=STIFFNESS, poisson=POISSON, membrane="nonlinear",
                          reference_gauge=GAUGE, rest_height_ratio=0.9)
    pressure_scale = GAUGE * model.vertex_areas[model.interior].max()
    imbalance = np.abs(model.nonlinear.reference_forces[model.interior]).max()
    assert imbalance < 1e-6 * pressure_scale  # f_int(X) = p0 a n: the reference is an equilibrium
    # the lowered reference itself is not its own inflation's rest shape: it leaves the reference out of balance
    assert np.abs(lowered.nonlinear.reference_forces[lowered.interior]).max() > 0.1 * pressure_scale


def test_the_model_rebuilds_its_rest_shape_for_new_parameters(inflated):
    _, reference, triangles, rim = inflated
    model = BubbleModel(reference, triangles, rim, stiffness=STIFFNESS, poisson=POISSON, membrane="nonlinear",
                        reference_gauge=GAUGE, inflated_rest=True)
    stiffer = model.with_parameters(stiffness=2 * STIFFNESS)
    assert stiffer.inflated_rest
    expected = inflated_rest_shape(reference, triangles, rim, 2 * STIFFNESS, POISSON, GAUGE).vertices
    np.testing.assert_allclose(stiffer.rest_vertices, expected, atol=1e-9)
    assert not model.with_parameters(rest_height_ratio=0.95).inflated_rest


def test_bad_input_is_named(inflated):
    _, reference, triangles, rim = inflated
    with pytest.raises(ValueError, match="gauge"):
        inflated_rest_shape(reference, triangles, rim, STIFFNESS, POISSON, 0.0)
    with pytest.raises(ValueError, match="inflated_rest"):
        BubbleModel(reference, triangles, rim, membrane="nonlinear", inflated_rest=True)  # no gauge
    with pytest.raises(ValueError, match="inflated_rest"):
        BubbleModel(reference, triangles, rim, membrane="nonlinear", reference_gauge=GAUGE, inflated_rest=True,
                    rest_height_ratio=0.9)
    with pytest.raises(ValueError, match="inflated_rest"):
        BubbleModel(reference, triangles, rim, reference_gauge=0.0, inflated_rest="yes")
    with pytest.raises(RestShapeError, match="out of balance"):
        inflated_rest_shape(reference, triangles, rim, STIFFNESS, POISSON, GAUGE, max_steps=1, max_imbalance=1e-6)


def test_a_dome_that_is_no_inflation_is_refused():
    # An elliptic dome drawn by a generator (as a mesh fitted to a depth image is) is not the equilibrium
    # shape of any inflated membrane at these parameters: there is no rest shape to find.
    vertices, triangles, rim = elliptic_dome(200, rim_z=0.054, centre=(0.04025, 0.0), height=0.03)
    with pytest.raises(RestShapeError, match="no rest shape inflates to this reference"):
        inflated_rest_shape(vertices, triangles, rim, STIFFNESS, POISSON, GAUGE)


def test_the_simulated_bubble_was_inflated_from_the_rest_shape_the_physics_finds():
    # The MuJoCo bubble (a different membrane discretisation) inflated its stress-free dome to the
    # shipped reference; from that reference, its gauge pressure and its own E*t and Poisson ratio the
    # inverse finds the simulator's stress-free mesh to 0.014 mm RMS (measured), where the best lowered
    # dome (`fem.geometry.lowered_dome`, the calibration's other rest shape) is 1.0 mm away.
    truth = np.load(SIMULATED_PRESS)
    simulator = json.loads(str(truth["parameters"]))["config"]
    gauge = float(truth["reference_pressure_pa"]) - simulator["atmospheric"]
    reference, rest, triangles, rim = (truth[k] for k in ("reference_vertices", "rest_vertices", "triangles", "rim"))
    found = inflated_rest_shape(reference, triangles, rim, simulator["young"] * simulator["thickness"],
                                simulator["poisson"], gauge)
    rms = np.sqrt(np.mean(np.sum((found.vertices - rest) ** 2, axis=1)))
    lowered = min(np.sqrt(np.mean(np.sum((geometry.lowered_dome(reference, rim, r) - rest) ** 2, axis=1)))
                  for r in np.arange(0.94, 1.0, 0.01))
    assert rms < 0.03e-3 and lowered > 0.5e-3, (rms, lowered)

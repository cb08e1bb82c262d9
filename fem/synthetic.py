"""Synthetic presses on a membrane model, from a forward solve: ground truth for tests, demo, benchmarks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fem.model import BubbleModel


@dataclass(frozen=True)
class SyntheticFrame:
    """One frame of a synthetic press.

    Attributes:
        forces: (M, 3) N, true external forces (zero on the rim).
        displacements: (M, 3) m, exact displacements under those forces (rim fixed).
        observed: (M, 3) m, displacements plus Gaussian noise.
        delta_p: Pa.
    """

    forces: np.ndarray
    displacements: np.ndarray
    observed: np.ndarray
    delta_p: float


def gaussian_press_forces(model: BubbleModel, centre, peak_pressure: float, radius: float,
                          shear=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(M, 3) N: a smooth indenter's load, a Gaussian pressure patch pushing into the bubble.

    Args:
        centre: (3,) m, point on or near the membrane where the pressure peaks.
        peak_pressure: Pa, normal pressure at the centre (positive pushes in).
        radius: m, 1/e radius of the patch.
        shear: (3,) Pa per Pa of normal pressure, a tangential traction added in proportion.
    """
    distance = np.linalg.norm(model.vertices - np.asarray(centre, dtype=float), axis=1)
    pressure = peak_pressure * np.exp(-((distance / radius) ** 2))
    pressure[model.rim] = 0.0
    traction = -pressure[:, None] * model.vertex_normals + pressure[:, None] * np.asarray(shear, dtype=float)
    return traction * model.vertex_areas[:, None]


def moving_press(model: BubbleModel, n_frames: int, noise: float, rng: np.random.Generator,
                 peak_pressure: float = 4000.0, radius: float = 0.008, travel: float = 0.02,
                 pressure_gain: float = 200.0) -> list[SyntheticFrame]:
    """A press that rises, slides across the top of the dome and releases, with noisy observations.

    Args:
        n_frames: number of frames.
        noise: m, standard deviation of the Gaussian noise on every displacement component.
        rng: source of the noise.
        peak_pressure: Pa, peak contact pressure at full load.
        radius: m, contact patch radius.
        travel: m, distance the contact slides along x over the sequence.
        pressure_gain: Pa of air-pressure rise at full load.
    """
    top = model.vertices[np.argmax(model.vertices[:, 2])]
    frames = []
    for k in range(n_frames):
        phase = k / max(n_frames - 1, 1)
        load = np.sin(np.pi * (0.1 + 0.8 * phase))  # never fully zero, peaks mid-sequence
        centre = top + np.array([travel * (phase - 0.5), 0.0, 0.0])
        forces = gaussian_press_forces(model, centre, peak_pressure * load, radius, shear=(0.1, 0.0, 0.0))
        delta_p = pressure_gain * load
        displacements = model.displacements_under(forces, delta_p)
        observed = displacements + rng.normal(0.0, noise, displacements.shape)
        observed[model.rim] = 0.0
        frames.append(SyntheticFrame(forces, displacements, observed, delta_p))
    return frames


PRESS_CLASSES = ("growing", "jumping", "two")


def press_sequence(model: BubbleModel, kind: str, n_frames: int, noise: float,
                   rng: np.random.Generator) -> list[SyntheticFrame]:
    """One of the solver's sequence classes, with noisy observations (``PRESS_CLASSES``).

    Args:
        kind: "growing" (a press whose patch grows from 4 to 12 mm while it slides 20 mm),
            "jumping" (an 8 mm press at a random place on the upper dome each frame) or "two"
            (two 6 mm presses moving apart).
        n_frames: number of frames (at least 2).
        noise: m, standard deviation of the Gaussian noise on every displacement component.
        rng: picks the jumping press's places, then draws the noise.
    """
    if kind not in PRESS_CLASSES:
        raise ValueError(f"kind: expected one of {PRESS_CLASSES}, got {kind!r}")
    if isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)) or n_frames < 2:
        raise ValueError(f"n_frames: expected an integer >= 2, got {n_frames!r}")
    top = model.vertices[np.argmax(model.vertices[:, 2])]
    upper = np.flatnonzero(model.interior & (model.vertices[:, 2] > 0.6 * top[2]))
    frames = []
    for k in range(n_frames):
        phase = k / (n_frames - 1)
        load = np.sin(np.pi * (0.1 + 0.8 * phase))
        if kind == "growing":
            centre = top + np.array([0.02 * (phase - 0.5), 0.0, 0.0])
            forces = gaussian_press_forces(model, centre, 4000.0 * load, 0.004 + 0.008 * phase, shear=(0.1, 0.0, 0.0))
        elif kind == "jumping":
            forces = gaussian_press_forces(model, model.vertices[rng.choice(upper)], 4000.0, 0.008)
        else:
            offset = np.array([0.005 + 0.015 * phase, 0.0, 0.0])
            forces = (gaussian_press_forces(model, top + offset, 3000.0 * load, 0.006)
                      + gaussian_press_forces(model, top - offset, 3000.0 * load, 0.006))
        delta_p = 200.0 * load
        displacements = model.displacements_under(forces, delta_p)
        observed = displacements + rng.normal(0.0, noise, displacements.shape)
        observed[model.rim] = 0.0
        frames.append(SyntheticFrame(forces, displacements, observed, delta_p))
    return frames

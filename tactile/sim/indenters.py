"""Indenter shapes for simulated presses, as MuJoCo-free descriptions.

An indenter is a rigid set of primitive parts in a body frame whose lowest point is at
``z = 0``; it is pressed down the ``-z`` axis of the pad. Families used for training:
``sphere``, ``cylinder``, ``edge``, ``box``, ``textured``; ``irregular`` (random convex
polyhedra) is held out for testing generalisation. The ``grasp`` set is what a gripper's pad
meets on an object wider than itself: a tilted flat face (``face``), a large cylinder on its
side (``roller``) and a large sphere (``dome``), which press a third of the pad or more.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

TRAIN_FAMILIES = ("sphere", "cylinder", "edge", "box", "textured")
HELD_OUT_FAMILIES = ("irregular",)
GRASP_FAMILIES = ("face", "roller", "dome")
FAMILY_SETS = {"train": TRAIN_FAMILIES, "held-out": HELD_OUT_FAMILIES, "grasp": GRASP_FAMILIES}
MAX_FACE_TILT = np.radians(8.0)  # rad, largest tilt of a ``face`` indenter off the gel plane
PART_TYPES = ("sphere", "capsule", "cylinder", "box", "ellipsoid", "mesh")


@dataclass(frozen=True)
class Part:
    """One primitive of an indenter.

    Attributes:
        kind: one of ``PART_TYPES``.
        size: (3,) m, MuJoCo geom size (radius / half-lengths; unused entries 0).
        pos: (3,) m, position in the indenter frame.
        quat: (4,) w, x, y, z orientation in the indenter frame.
        vertices: (V, 3) m, mesh vertices in the part frame (``kind == "mesh"`` only).
    """

    kind: str
    size: tuple
    pos: tuple = (0.0, 0.0, 0.0)
    quat: tuple = (1.0, 0.0, 0.0, 0.0)
    vertices: np.ndarray | None = None

    def __post_init__(self):
        if self.kind not in PART_TYPES:
            raise ValueError(f"kind: expected one of {PART_TYPES}, got {self.kind!r}")

    def support_below(self) -> float:
        """How far (m) the part reaches below its own position along ``-z`` of the indenter."""
        rotation = Rotation.from_quat(self.quat, scalar_first=True).as_matrix()
        d = rotation.T @ np.array([0.0, 0.0, -1.0])  # -z in the part frame
        s = np.asarray(self.size, dtype=np.float64)
        if self.kind == "sphere":
            return float(s[0])
        if self.kind == "capsule":
            return float(s[0] + s[1] * abs(d[2]))
        if self.kind == "cylinder":
            return float(s[0] * np.hypot(d[0], d[1]) + s[1] * abs(d[2]))
        if self.kind == "box":
            return float(np.abs(d) @ s)
        if self.kind == "ellipsoid":
            return float(np.linalg.norm(s * d))
        return float(np.max(self.vertices @ d))


@dataclass(frozen=True)
class Indenter:
    """A rigid indenter: its family name and parts, lowest point at ``z = 0``."""

    family: str
    parts: tuple


def _lowered(family: str, parts: list[Part]) -> Indenter:
    bottom = min(p.pos[2] - p.support_below() for p in parts)
    shifted = tuple(Part(p.kind, p.size, (p.pos[0], p.pos[1], p.pos[2] - bottom), p.quat, p.vertices)
                    for p in parts)
    return Indenter(family, shifted)


def _quat(rotation: Rotation) -> tuple:
    return tuple(rotation.as_quat(scalar_first=True))


def random_indenter(family: str, rng: np.random.Generator) -> Indenter:
    """Draw an indenter of ``family`` with random size and yaw (sizes in m, a few mm)."""
    yaw = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi))
    if family == "sphere":
        parts = [Part("sphere", (rng.uniform(1.5e-3, 6e-3), 0, 0))]
    elif family == "cylinder":
        if rng.random() < 0.5:  # flat-ended punch
            parts = [Part("cylinder", (rng.uniform(1e-3, 3.5e-3), 3e-3, 0))]
        else:  # lying on its side: a line contact
            tilt = yaw * Rotation.from_euler("x", np.pi / 2)
            parts = [Part("cylinder", (rng.uniform(1e-3, 3e-3), rng.uniform(2e-3, 6e-3), 0), quat=_quat(tilt))]
    elif family == "edge":
        rotation = yaw * Rotation.from_euler("x", np.pi / 4)
        half = rng.uniform(1.5e-3, 3e-3)
        parts = [Part("box", (rng.uniform(2e-3, 6e-3), half, half), quat=_quat(rotation))]
    elif family == "box":
        parts = [Part("box", (rng.uniform(1e-3, 4e-3), rng.uniform(1e-3, 4e-3), 2e-3), quat=_quat(yaw))]
    elif family == "textured":
        count = int(rng.integers(2, 4))
        pitch = rng.uniform(1.5e-3, 3e-3)
        radius = rng.uniform(0.5e-3, 0.45 * pitch)
        offsets = (np.arange(count) - (count - 1) / 2) * pitch
        rotation = yaw.as_matrix()
        parts = [Part("sphere", (radius * rng.uniform(0.9, 1.1), 0, 0),
                      tuple(rotation @ np.array([ox, oy, rng.uniform(0, 0.15e-3)])))
                 for ox in offsets for oy in offsets]
    elif family == "irregular":
        axes = rng.uniform(2e-3, 5e-3, size=3)
        directions = rng.normal(size=(int(rng.integers(30, 60)), 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        vertices = directions * axes * rng.uniform(0.8, 1.0, size=(len(directions), 1))
        parts = [Part("mesh", (0, 0, 0), quat=_quat(Rotation.random(random_state=rng.integers(2**31))),
                      vertices=vertices)]
    elif family == "face":  # an object's side, wider than the pad, meeting it at a small angle
        axis = rng.uniform(-np.pi, np.pi)
        tilt = Rotation.from_rotvec(rng.uniform(0, MAX_FACE_TILT) * np.array([np.cos(axis), np.sin(axis), 0.0]))
        parts = [Part("box", (rng.uniform(6e-3, 14e-3), rng.uniform(6e-3, 14e-3), 3e-3), quat=_quat(tilt * yaw))]
    elif family == "roller":  # a bottle or handle lying across the pad
        tilt = yaw * Rotation.from_euler("x", np.pi / 2)
        parts = [Part("cylinder", (rng.uniform(4e-3, 20e-3), 15e-3, 0), quat=_quat(tilt))]
    elif family == "dome":
        parts = [Part("sphere", (rng.uniform(8e-3, 30e-3), 0, 0))]
    else:
        raise ValueError(f"family: expected one of {sum(FAMILY_SETS.values(), ())}, got {family!r}")
    return _lowered(family, parts)

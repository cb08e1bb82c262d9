"""Graspable objects generated in code: compounds of primitives and seeded convex meshes.

Each object is a rigid set of ``tactile.sim.indenters.Part``s in a body frame whose origin is
its grasp centre, with the body ``y`` axis across the narrow side: a gripper whose fingers
close along the body ``y`` axis at the origin grasps it between the pads. Grasp widths are
at most 75 mm (the gripper opens to 90 mm) and the origin is at least 18 mm above the lowest
point, so the fingertips clear the table. ``light_bulb`` is the Lift training object.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial import ConvexHull

from tactile.sim.indenters import Part

_GEOM_TYPES = {
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER, "box": mujoco.mjtGeom.mjGEOM_BOX,
    "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID, "mesh": mujoco.mjtGeom.mjGEOM_MESH,
}
_X_AXIS = (np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0)  # turns a part's z axis onto x
# m, rolling resistance of every object (MuJoCo's torque per unit normal force): a round
# object set down rolls to a stop within centimetres, as on a real table, instead of rolling
# on for ever (a rolling-resistance coefficient of 0.036 for the 28 mm bulb).
ROLLING_FRICTION = 0.001


@dataclass(frozen=True)
class ObjectShape:
    """A graspable object.

    Attributes:
        name: catalogue key, also the MuJoCo body name prefix.
        parts: the primitives, in the body frame (origin = grasp centre).
        density: kg/m^3 of every part.
        friction: sliding friction coefficient against non-gel surfaces.
        rgba: (4,) colour.
    """

    name: str
    parts: tuple
    density: float = 400.0
    friction: float = 0.8
    rgba: tuple = (0.8, 0.5, 0.2, 1.0)


def _z_rotation(angle: float) -> tuple:
    return (np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2))


def _rock(seed: int, radius: float) -> tuple:
    """A seeded convex polyhedron: the hull of 24 points on a bumpy sphere of ``radius`` m,
    centred on its centroid and turned to rest on its stable face (the face plane nearest the
    centroid, onto which a uniform solid settles)."""
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(24, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points = directions * radius * rng.uniform(0.7, 1.0, size=(24, 1)) * [1.0, 0.8, 0.75]
    hull = ConvexHull(points)
    apex = points[hull.vertices].mean(axis=0)
    tetra = points[hull.simplices]  # (F, 3, 3): each face with the apex makes a tetrahedron
    volumes = np.abs(np.einsum("ij,ij->i", tetra[:, 0] - apex, np.cross(tetra[:, 1] - apex, tetra[:, 2] - apex)))
    centroid = (volumes[:, None] * (tetra.sum(axis=1) + apex) / 4).sum(axis=0) / volumes.sum()
    normals, offsets = hull.equations[:, :3], hull.equations[:, 3]
    down = normals[np.argmin(-(normals @ centroid + offsets))]  # outward normal of the stable face
    rotation = np.empty(9)
    quat = np.empty(4)
    mujoco.mju_quatZ2Vec(quat, -down)  # takes z onto -down; its inverse takes down onto -z
    mujoco.mju_negQuat(quat, quat.copy())
    mujoco.mju_quat2Mat(rotation, quat)
    vertices = (points[hull.vertices] - centroid) @ rotation.reshape(3, 3).T
    return (Part("mesh", (0, 0, 0), vertices=vertices),)


def _ring(radius: float, wall: float, half_height: float, count: int = 8) -> tuple:
    """A short polygonal tube about the z axis: ``count`` boxes of wall thickness ``2 * wall`` m."""
    half = radius * np.tan(np.pi / count)
    return tuple(Part("box", (wall, half + wall, half_height),
                      (radius * np.cos(a), radius * np.sin(a), 0.0), _z_rotation(a))
                 for a in 2 * np.pi * np.arange(count) / count)


def _catalogue() -> dict[str, ObjectShape]:
    shapes = [
        ObjectShape("light_bulb", (
            Part("sphere", (0.028, 0, 0)),
            Part("cylinder", (0.014, 0.012, 0), (0.034, 0, 0), _X_AXIS),
            Part("cylinder", (0.012, 0.012, 0), (0.056, 0, 0), _X_AXIS),
            Part("sphere", (0.006, 0, 0), (0.069, 0, 0))), density=250.0, rgba=(0.95, 0.95, 0.8, 1)),
        ObjectShape("apple", (
            Part("ellipsoid", (0.036, 0.036, 0.031)),
            Part("capsule", (0.003, 0.008, 0), (0, 0, 0.036)),
            Part("ellipsoid", (0.012, 0.005, 0.002), (0.01, 0, 0.04))), density=800.0,
            rgba=(0.8, 0.1, 0.1, 1)),
        ObjectShape("pear", (Part("sphere", (0.032, 0, 0)), Part("sphere", (0.022, 0, 0), (0, 0, 0.036)),
                             Part("capsule", (0.003, 0.008, 0), (0, 0, 0.064))), density=700.0,
                    rgba=(0.7, 0.8, 0.2, 1)),
        ObjectShape("egg", (Part("ellipsoid", (0.032, 0.024, 0.024)),), density=1000.0, rgba=(0.95, 0.9, 0.8, 1)),
        ObjectShape("lemon", (Part("ellipsoid", (0.035, 0.026, 0.026)), Part("sphere", (0.007, 0, 0), (0.034, 0, 0)),
                              Part("sphere", (0.007, 0, 0), (-0.034, 0, 0))), density=900.0, rgba=(1, 0.9, 0.1, 1)),
        ObjectShape("cube", (Part("box", (0.025, 0.025, 0.025)),), rgba=(0.2, 0.5, 0.9, 1)),
        ObjectShape("can", (Part("cylinder", (0.03, 0.045, 0)),), density=500.0, rgba=(0.7, 0.7, 0.75, 1)),
        ObjectShape("bottle", (Part("cylinder", (0.03, 0.05, 0)), Part("cylinder", (0.012, 0.02, 0), (0, 0, 0.065)),
                               Part("cylinder", (0.014, 0.004, 0), (0, 0, 0.087))), density=300.0,
                    rgba=(0.2, 0.7, 0.4, 1)),
        ObjectShape("mug", (Part("cylinder", (0.032, 0.04, 0)),
                            Part("capsule", (0.006, 0.02, 0), (0.045, 0, 0)),
                            Part("capsule", (0.006, 0.008, 0), (0.038, 0, 0.02), _X_AXIS),
                            Part("capsule", (0.006, 0.008, 0), (0.038, 0, -0.02), _X_AXIS)), rgba=(0.9, 0.9, 0.95, 1)),
        ObjectShape("dumbbell", (Part("capsule", (0.012, 0.03, 0), quat=_X_AXIS),
                                 Part("sphere", (0.025, 0, 0), (0.055, 0, 0)),
                                 Part("sphere", (0.025, 0, 0), (-0.055, 0, 0))), density=900.0,
                    rgba=(0.3, 0.3, 0.3, 1)),
        ObjectShape("hammer", (Part("box", (0.07, 0.012, 0.012), (0.01, 0, 0)),
                               Part("box", (0.012, 0.035, 0.018), (-0.07, 0, -0.004))), density=600.0,
                    rgba=(0.6, 0.4, 0.2, 1)),
        ObjectShape("screwdriver", (Part("capsule", (0.016, 0.035, 0), quat=_X_AXIS),
                                    Part("capsule", (0.004, 0.04, 0), (0.085, 0, 0), _X_AXIS)), density=500.0,
                    rgba=(0.9, 0.2, 0.2, 1)),
        ObjectShape("banana", tuple(
            Part("capsule", (0.018, 0.025, 0), (0.06 * np.sin(t), 0.0, 0.05 * (np.cos(t) - 1)),
                 (np.cos((np.pi / 2 - t) / 2), 0.0, np.sin((np.pi / 2 - t) / 2), 0.0))
            for t in (-0.7, 0.0, 0.7)), density=900.0, rgba=(1, 0.85, 0.2, 1)),
        ObjectShape("carrot", (Part("capsule", (0.02, 0.02, 0), quat=_X_AXIS),
                               Part("capsule", (0.014, 0.02, 0), (0.04, 0, 0), _X_AXIS),
                               Part("capsule", (0.008, 0.02, 0), (0.075, 0, 0), _X_AXIS)), density=900.0,
                    rgba=(1, 0.5, 0.1, 1)),
        ObjectShape("mushroom", (Part("cylinder", (0.014, 0.025, 0)),
                                 Part("ellipsoid", (0.036, 0.036, 0.018), (0, 0, 0.03))), density=500.0,
                    rgba=(0.85, 0.75, 0.6, 1)),
        ObjectShape("duck", (Part("ellipsoid", (0.04, 0.03, 0.025)), Part("sphere", (0.018, 0, 0), (0.03, 0, 0.03)),
                             Part("box", (0.01, 0.006, 0.003), (0.052, 0, 0.028))), density=300.0,
                    rgba=(1, 0.9, 0.0, 1)),
        ObjectShape("l_block", (Part("box", (0.04, 0.02, 0.02)), Part("box", (0.02, 0.02, 0.02), (0.02, 0, 0.04))),
                    rgba=(0.5, 0.2, 0.7, 1)),
        ObjectShape("t_block", (Part("box", (0.05, 0.02, 0.02)), Part("box", (0.015, 0.02, 0.03), (0, 0, -0.0)),
                                Part("box", (0.015, 0.02, 0.02), (0.0, 0, 0.04))), rgba=(0.1, 0.6, 0.6, 1)),
        ObjectShape("cross", (Part("box", (0.05, 0.015, 0.02)), Part("box", (0.015, 0.035, 0.02), (0.03, 0, 0))),
                    rgba=(0.8, 0.3, 0.5, 1)),
        ObjectShape("bowling_pin", (Part("sphere", (0.028, 0, 0)), Part("capsule", (0.014, 0.02, 0), (0, 0, 0.035)),
                                    Part("sphere", (0.018, 0, 0), (0, 0, 0.07))), density=600.0,
                    rgba=(0.95, 0.95, 0.95, 1)),
        ObjectShape("ring", _ring(0.028, 0.006, 0.02), density=700.0, rgba=(0.7, 0.6, 0.1, 1)),
        ObjectShape("star", tuple(Part("box", (0.02, 0.011, 0.02), (0.015 * np.cos(a), 0.015 * np.sin(a), 0), _z_rotation(a))
                                  for a in np.arange(5) * 2 * np.pi / 5), rgba=(0.9, 0.6, 0.9, 1)),
        ObjectShape("rock_a", _rock(11, 0.04), density=900.0, rgba=(0.5, 0.45, 0.4, 1)),
        ObjectShape("rock_b", _rock(23, 0.038), density=900.0, rgba=(0.4, 0.4, 0.45, 1)),
    ]
    return {shape.name: shape for shape in shapes}


OBJECTS = _catalogue()
TRAIN_OBJECT = "light_bulb"


def get_object(name: str) -> ObjectShape:
    """The catalogue entry ``name``; ValueError naming ``object_name`` when unknown."""
    if name not in OBJECTS:
        raise ValueError(f"object_name: expected one of {sorted(OBJECTS)}, got {name!r}")
    return OBJECTS[name]


def add_object(spec: mujoco.MjSpec, shape: ObjectShape, body_name: str = "object") -> mujoco.MjsBody:
    """Add ``shape`` as a free body called ``body_name`` (geoms ``<body_name>_<i>``) to ``spec``."""
    body = spec.worldbody.add_body(name=body_name, pos=[0, 0, 0.5])
    body.add_freejoint(name=body_name)
    for i, part in enumerate(shape.parts):
        kwargs = {}
        if part.kind == "mesh":
            mesh_name = f"{body_name}_mesh{i}"
            spec.add_mesh(name=mesh_name, uservert=np.asarray(part.vertices).ravel().tolist())
            kwargs["meshname"] = mesh_name
        body.add_geom(name=f"{body_name}_{i}", type=_GEOM_TYPES[part.kind], size=list(part.size),
                      pos=list(part.pos), quat=list(part.quat), rgba=list(shape.rgba), density=shape.density,
                      friction=[shape.friction, 0.005, ROLLING_FRICTION], condim=6, **kwargs)
    return body

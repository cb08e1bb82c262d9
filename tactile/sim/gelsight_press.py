"""One indenter pressed onto a fixed GelSight pad in MuJoCo, with normal force, shear and twist.

The pad's sensor frame is the world frame (gel facing ``+z``). The indenter hangs on slide
joints along x, y, z and a hinge about z; a load ramped in over ``ramp_time`` and then held
pushes it into the gel. After ``duration`` the pad reports the height map and the contact
wrench that MuJoCo's contact forces put on it. Presses use the taxel gel (``PRESS_PAD``)
unless given another pad configuration.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np

from tactile.sim.gelsight_pad import GelSightPad, GelSightPadConfig, PadFrame, attach_gelsight_pad
from tactile.sim.indenters import Indenter

PAD = "pad"
INDENTER = "indenter"
# The pad of the dataset presses: the taxel gel, whose normal force follows the indented area
# and depth (the box gel's follows the number of contact points; see ``gelsight_pad``).
PRESS_PAD = GelSightPadConfig(gel_model="taxels")
TAXEL_ARENA_BYTES = 256 * 2**20
_GEOM_TYPES = {
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER, "box": mujoco.mjtGeom.mjGEOM_BOX,
    "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID, "mesh": mujoco.mjtGeom.mjGEOM_MESH,
}


@dataclass(frozen=True)
class PressLoad:
    """The load applied to the indenter (by the press, not by the pad).

    Attributes:
        normal: N, > 0, pushes the indenter down into the gel.
        shear: (2,) N, tangential push along the sensor x and y.
        twist: N*m, about the sensor z axis.
        position: (2,) m, where the indenter starts over the sensing area.
        yaw: rad, initial rotation about z.
    """

    normal: float
    shear: tuple = (0.0, 0.0)
    twist: float = 0.0
    position: tuple = (0.0, 0.0)
    yaw: float = 0.0


@dataclass(frozen=True)
class PressConfig:
    """Simulation settings of a press.

    Attributes:
        timestep: s, physics step.
        ramp_time: s, the load ramps linearly to its full value over this time.
        duration: s, simulated time of the whole press (ramp and hold), at least ``ramp_time``.
        mass: kg, indenter mass.
        damping: N*s/m of the slide joints (1e-4 of it, N*m*s/rad, on the twist hinge).
        gap: m, start gap of the indenter above the gel (>= 0).
    """

    timestep: float = 5e-4
    ramp_time: float = 0.03
    duration: float = 0.08
    mass: float = 0.02
    damping: float = 2.0
    gap: float = 1e-4

    def __post_init__(self):
        for name in ("timestep", "ramp_time", "duration", "mass"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
        for name in ("damping", "gap"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: expected a finite number >= 0, got {value!r}")
        if self.duration < self.ramp_time or self.timestep > self.ramp_time:
            raise ValueError(f"press timing: expected timestep <= ramp_time <= duration s, got timestep "
                             f"{self.timestep!r}, ramp_time {self.ramp_time!r}, duration {self.duration!r}")


@functools.lru_cache(maxsize=4)
def _pad_scene(pad: GelSightPadConfig, press: PressConfig) -> mujoco.MjSpec:
    """The press scene without the indenter: options and the pad. Built once per pad and press
    configuration and copied for each press (``MjSpec.copy`` takes a few ms; adding the taxel
    gel's thousands of geoms one by one takes tens)."""
    spec = mujoco.MjSpec()
    spec.option.timestep = press.timestep
    spec.option.gravity = [0, 0, 0]
    spec.option.noslip_iterations = 10
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 50.0
    if pad.gel_model == "taxels":
        # Hundreds of contacts: room for the solver's matrices. The taxel contacts stick without
        # noslip (measured: the same wrench to 1e-3 N), and noslip's dense matrix of all the
        # contact rows would cost ten times the rest of the step.
        spec.memory = TAXEL_ARENA_BYTES
        spec.option.noslip_iterations = 0
    attach_gelsight_pad(spec.worldbody, PAD, pad)
    return spec


def build_press_model(indenter: Indenter, pad: GelSightPadConfig, press: PressConfig) -> mujoco.MjModel:
    """Compile a scene with the pad at the origin and ``indenter`` above it."""
    spec = _pad_scene(pad, press).copy()
    body = spec.worldbody.add_body(name=INDENTER, pos=[0, 0, press.gap])
    for axis, name in (([1, 0, 0], "x"), ([0, 1, 0], "y"), ([0, 0, 1], "z")):
        body.add_joint(name=f"slide_{name}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis, damping=press.damping)
    body.add_joint(name="twist", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], damping=press.damping * 1e-4)
    for i, part in enumerate(indenter.parts):
        kwargs = {}
        if part.kind == "mesh":
            spec.add_mesh(name=f"mesh{i}", uservert=np.asarray(part.vertices).ravel().tolist())
            kwargs["meshname"] = f"mesh{i}"
        body.add_geom(name=f"part{i}", type=_GEOM_TYPES[part.kind], size=list(part.size), pos=list(part.pos),
                      quat=list(part.quat), rgba=[0.6, 0.3, 0.2, 1], **kwargs)
    body.mass = press.mass
    body.inertia = [press.mass * 1e-5] * 3
    body.ipos = [0, 0, 0]
    body.explicitinertial = True
    return spec.compile()


def simulate_press(indenter: Indenter, load: PressLoad, rng: np.random.Generator,
                   pad: GelSightPadConfig | None = None, press: PressConfig | None = None) -> PadFrame:
    """Press ``indenter`` onto the pad with ``load`` and return the pad's final frame.

    Args:
        indenter: the shape.
        load: applied normal force, shear, twist and start placement.
        rng: picks the frame's contact points.
        pad, press: pad and simulation parameters (``PRESS_PAD`` and ``PressConfig()`` when None).

    Returns:
        ``PadFrame`` at the end of the hold: height map (m), mask, points, and the wrench
        (N, N*m) on the pad in the sensor frame.
    """
    pad = pad or PRESS_PAD
    press = press or PressConfig()
    if not (np.isfinite(load.normal) and load.normal > 0):
        raise ValueError(f"load.normal: expected a positive force in N, got {load.normal!r}")
    model = build_press_model(indenter, pad, press)
    data = mujoco.MjData(model)
    joints = [model.joint(name).dofadr[0] for name in ("slide_x", "slide_y", "slide_z", "twist")]
    qpos = [model.joint(name).qposadr[0] for name in ("slide_x", "slide_y", "twist")]
    data.qpos[qpos] = [load.position[0], load.position[1], load.yaw]
    applied = np.array([load.shear[0], load.shear[1], -load.normal, load.twist])
    steps = int(round(press.duration / press.timestep))
    for step in range(steps):
        data.qfrc_applied[joints] = applied * min(1.0, step * press.timestep / press.ramp_time)
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    return GelSightPad(model, PAD, pad).frame(data, rng)

"""MuJoCo simulation of an air-filled soft-bubble sensor: the ground truth for the bubble estimators.

The membrane is a MuJoCo 2D flex (``integrator="discrete"``, linear membrane elasticity with
Young's modulus, Poisson ratio and thickness) on the project's elliptic-dome mesh, rim pinned.
MuJoCo has no gas model, so every step the air pressure is applied as follower forces: the
gauge pressure times each triangle's current area vector, lumped a third to each vertex. The
pressure follows the isothermal ideal-gas law ``p_abs (V + V_dead) = const`` over the current
enclosed volume plus the dead volume of the sensor body; the gas amount is fixed by inflating
the stress-free dome at a constant reference gauge pressure and sealing it at equilibrium.

A rigid indenter (sphere, cylinder, box edge, flat plate, irregular cluster) hangs on three
slide joints and one twist hinge driven by stiff position servos. A press is: approach along
the inward normal, press in, hold, slide (shear), twist, hold, release. Per recorded frame
the simulation returns vertex positions, the air pressure, the contact force on every
membrane vertex (from MuJoCo's contact constraint forces, ``mj_contactForce``, split over
the contacted triangle's vertices with the weights of MuJoCo's own contact Jacobian), the
net wrench on the membrane and the servo force on the indenter.

Everything is in the sensor's mesh frame (the simulation's world frame), SI units. "Force on
the membrane" is the force the indenter applies to the membrane. ``mujoco`` is imported only
when a simulation is built.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from fem import elliptic_dome

ATMOSPHERIC_PA = 101325.0  # Pa, standard atmosphere
INDENTER_KINDS = ("sphere", "cylinder", "box_edge", "plate", "irregular")
PHASES = ("settle", "press", "hold", "slide", "twist", "hold_end", "release")


def _check_positive(name: str, value: float) -> None:
    if not (np.isfinite(value) and value > 0.0):
        raise ValueError(f"{name}: expected a finite value > 0, got {value!r}")


@dataclass(frozen=True)
class BubbleSimConfig:
    """Physical and numerical parameters of the simulated bubble (SI units).

    Attributes:
        n_vertices: membrane mesh vertex count (the ``fem.elliptic_dome`` generator).
        semi_axes: (a, b) m, rim ellipse semi-axes along mesh x and y.
        dome_height: m, stress-free dome height above the rim plane.
        bulge: dome profile parameter in (0, 1] (see ``fem.meshes.dome_height_profile``).
        rim_z: m, rim plane height in the mesh frame (0.054 like the real sensor).
        centre: (x, y) m, rim ellipse centre in the mesh frame.
        young: Pa, latex Young's modulus.
        poisson: Poisson ratio, in [0, 0.5).
        thickness: m, membrane thickness (E * thickness is the membrane stiffness).
        density: kg/m^3, latex density (sets the flex mass).
        mass_scaling: factor on the membrane's mass. Quasi-static mass scaling: the presses
            are slow, so inertia hardly matters, while a heavier membrane lets MuJoCo's soft
            contacts (whose stiffness scales with the effective mass of the constraint) stay
            stiff at a 1 ms step, keeping penetration far below the deflection.
        elastic_damping: s, MuJoCo flex elasticity damping (Rayleigh, stiffness-proportional);
            numerical damping so the quasi-static presses settle.
        reference_gauge: Pa, gauge pressure at which the dome is inflated and sealed.
        dead_volume: m^3, air volume of the sensor body below the rim plane.
        atmospheric: Pa, ambient absolute pressure.
        timestep: s, simulation step.
        contact_radius: m, collision half-thickness of the flex surface.
        solref: (timeconst s, dampratio) of membrane contacts.
        solimp: (dmin, dmax, width m, midpoint, power) of membrane contacts.
        friction: sliding friction coefficient membrane/indenter.
        servo_kp: N/m, stiffness of the indenter's translational position servos.
        servo_kp_twist: N*m/rad, stiffness of the twist servo.
        indenter_mass: kg.
        settle_steps: steps to inflate the stress-free dome to its reference shape.
    """

    n_vertices: int = 390
    semi_axes: tuple[float, float] = (0.0575, 0.040)
    dome_height: float = 0.040
    bulge: float = 0.75
    rim_z: float = 0.054
    centre: tuple[float, float] = (0.04025, 0.0)
    young: float = 1.2e6
    poisson: float = 0.45
    thickness: float = 0.00065
    density: float = 1000.0
    mass_scaling: float = 10.0
    elastic_damping: float = 0.01
    reference_gauge: float = 1500.0
    dead_volume: float = 1.0e-4
    atmospheric: float = ATMOSPHERIC_PA
    timestep: float = 0.001
    contact_radius: float = 0.0003
    solref: tuple[float, float] = (0.002, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.0005, 0.5, 2.0)
    friction: float = 0.6
    servo_kp: float = 2.0e4
    servo_kp_twist: float = 2.0
    indenter_mass: float = 0.05
    settle_steps: int = 400

    def __post_init__(self):
        if int(self.n_vertices) != self.n_vertices or self.n_vertices < 50:
            raise ValueError(f"n_vertices: expected an integer >= 50, got {self.n_vertices!r}")
        for name in ("dome_height", "young", "thickness", "density", "mass_scaling", "reference_gauge",
                     "dead_volume", "atmospheric", "timestep", "contact_radius", "friction",
                     "servo_kp", "servo_kp_twist", "indenter_mass"):
            _check_positive(name, float(getattr(self, name)))
        if len(self.semi_axes) != 2:
            raise ValueError(f"semi_axes: expected (a, b) in m, got {self.semi_axes!r}")
        for value in self.semi_axes:
            _check_positive("semi_axes", float(value))
        if not 0.0 <= self.poisson < 0.5:
            raise ValueError(f"poisson: expected a value in [0, 0.5), got {self.poisson!r}")
        if not 0.0 <= self.elastic_damping < 1.0:
            raise ValueError(f"elastic_damping: expected a value in [0, 1) s, got {self.elastic_damping!r}")
        if len(self.solref) != 2 or self.solref[0] < 2.0 * self.timestep:
            raise ValueError(f"solref: expected (timeconst >= 2 * timestep s, dampratio), got {self.solref!r}")
        if len(self.solimp) != 5 or not 0.0 < self.solimp[0] <= self.solimp[1] < 1.0:
            raise ValueError(f"solimp: expected (dmin <= dmax < 1, width, mid, power), got {self.solimp!r}")
        if self.settle_steps < 10:
            raise ValueError(f"settle_steps: expected >= 10, got {self.settle_steps!r}")

    @property
    def stiffness(self) -> float:
        """Membrane stiffness E * thickness, N/m (the FEM model's ``stiffness``)."""
        return self.young * self.thickness

    def mesh(self):
        """The stress-free membrane mesh: ``(vertices (M, 3) m, triangles (T, 3), rim (R,))``."""
        return elliptic_dome(n_vertices=int(self.n_vertices), semi_axes=tuple(self.semi_axes),
                             height=self.dome_height, bulge=self.bulge, rim_z=self.rim_z,
                             centre=tuple(self.centre))

    def to_dict(self) -> dict:
        """A JSON-ready dict of every field."""
        return {key: (list(value) if isinstance(value, tuple) else value)
                for key, value in asdict(self).items()}


@dataclass(frozen=True)
class Indenter:
    """A rigid indenter. Its frame: origin at the tip, +z the pressing direction.

    Attributes:
        kind: one of ``INDENTER_KINDS``.
        size: m, characteristic size: sphere radius, cylinder face radius, box-edge and
            plate half-width, irregular cluster radius.
        seed: seeds the irregular shape (ignored by the others).
    """

    kind: str
    size: float
    seed: int = 0

    def __post_init__(self):
        if self.kind not in INDENTER_KINDS:
            raise ValueError(f"kind: expected one of {INDENTER_KINDS}, got {self.kind!r}")
        _check_positive("size", float(self.size))

    def geoms_xml(self, friction: float, solref: str, solimp: str) -> str:
        """MJCF ``<geom>`` elements of the indenter in its own frame (tip at the origin).

        ``solref``, ``solimp``: MJCF attribute strings, the same as the membrane's so that
        MuJoCo's mixing of the two bodies' contact parameters leaves them unchanged.
        """
        s = float(self.size)
        common = (f'friction="{friction} 0.005 0.0001" solref="{solref}" solimp="{solimp}" '
                  'contype="1" conaffinity="1" rgba="0.8 0.3 0.2 1"')
        if self.kind == "sphere":
            return f'<geom type="sphere" size="{s}" pos="0 0 {-s}" {common}/>'
        if self.kind == "cylinder":
            return f'<geom type="cylinder" size="{s} 0.01" pos="0 0 -0.01" {common}/>'
        if self.kind == "box_edge":
            # A square bar rotated 45 deg about its long (x) axis: one edge leads.
            half = 0.004
            return (f'<geom type="box" size="{s} {half} {half}" pos="0 0 {-half * np.sqrt(2.0)}" '
                    f'euler="45 0 0" {common}/>')
        if self.kind == "plate":
            return f'<geom type="box" size="{s} {0.75 * s} 0.003" pos="0 0 -0.003" {common}/>'
        rng = np.random.default_rng(self.seed)
        geoms = []
        for k in range(4):
            radius = s * rng.uniform(0.35, 0.6)
            offset = rng.uniform(-0.6, 0.6, size=2) * s
            lift = 0.0 if k == 0 else rng.uniform(0.1, 0.5) * radius
            if k % 2 == 0:
                geoms.append(f'<geom type="sphere" size="{radius:.5f}" '
                             f'pos="{offset[0]:.5f} {offset[1]:.5f} {-radius - lift:.5f}" {common}/>')
            else:
                angle = rng.uniform(0.0, 180.0)
                geoms.append(f'<geom type="capsule" size="{radius:.5f} {0.5 * s:.5f}" '
                             f'pos="{offset[0]:.5f} {offset[1]:.5f} {-radius - lift:.5f}" '
                             f'euler="90 0 {angle:.2f}" {common}/>')
        return "\n".join(geoms)


@dataclass(frozen=True)
class PressPlan:
    """One press: where, how deep, how far it slides and twists, and how long each phase lasts.

    Attributes:
        vertex: index of the non-rim reference vertex the indenter aims at.
        depth: m, servo travel past first touch along the inward normal.
        slide: (dx, dy) m, tangential servo travel during the slide phase.
        twist: rad, servo rotation about the pressing axis during the twist phase.
        standoff: m, start distance outside the reference surface.
        steps: steps per phase, in the order of ``PHASES``.
        frame_every: record one frame every this many steps.
    """

    vertex: int
    depth: float = 0.006
    slide: tuple[float, float] = (0.003, 0.0)
    twist: float = 0.15
    standoff: float = 0.003
    steps: tuple[int, ...] = (40, 200, 60, 150, 150, 60, 140)
    frame_every: int = 20

    def __post_init__(self):
        _check_positive("depth", float(self.depth))
        _check_positive("standoff", float(self.standoff))
        if len(self.slide) != 2 or not np.all(np.isfinite(self.slide)):
            raise ValueError(f"slide: expected (dx, dy) in m, got {self.slide!r}")
        if not np.isfinite(self.twist):
            raise ValueError(f"twist: expected a finite angle in rad, got {self.twist!r}")
        if len(self.steps) != len(PHASES) or min(self.steps) < 1:
            raise ValueError(f"steps: expected {len(PHASES)} positive step counts {PHASES}, got {self.steps!r}")
        if self.frame_every < 1:
            raise ValueError(f"frame_every: expected >= 1, got {self.frame_every!r}")

    def servo_targets(self) -> np.ndarray:
        """(S, 4) servo targets per step: x, y, z (m, indenter base frame) and twist (rad)."""
        targets = []
        position = np.zeros(4)
        ends = {"press": np.array([0.0, 0.0, self.standoff + self.depth, 0.0])}
        ends["slide"] = ends["press"] + np.array([self.slide[0], self.slide[1], 0.0, 0.0])
        ends["twist"] = ends["slide"] + np.array([0.0, 0.0, 0.0, self.twist])
        ends["release"] = np.zeros(4)
        for phase, count in zip(PHASES, self.steps):
            start = position
            end = ends.get(phase, position)
            s = (np.arange(1, count + 1) / count)[:, None]
            smooth = s * s * (3.0 - 2.0 * s)  # smoothstep, zero velocity at both ends
            targets.append(start + smooth * (end - start))
            position = end
        return np.concatenate(targets)

    def phase_of_steps(self) -> np.ndarray:
        """(S,) int index into ``PHASES`` of every step."""
        return np.repeat(np.arange(len(PHASES)), self.steps)


@dataclass(frozen=True)
class PressResult:
    """Per-frame ground truth of one press, mesh frame, SI units. F frames, M vertices.

    Attributes:
        t: (F,) s, simulation time of each frame.
        phase: (F,) int, index into ``PHASES``.
        vertices: (F, M, 3) m, membrane vertex positions.
        pressure: (F,) Pa, absolute air pressure.
        vertex_forces: (F, M, 3) N, contact force on each membrane vertex.
        net_wrench: (F, 6) N, N*m, contact wrench on the membrane about the mesh origin
            ``[Fx, Fy, Fz, Tx, Ty, Tz]`` (torque from the actual contact points).
        servo_force: (F, 3) N, force the servos apply to the indenter, mesh frame.
        indenter_pose: (F, 4, 4), mesh_from_indenter rigid transform.
        penetration: (F,) m, deepest contact penetration (0 when not in contact).
        n_contacts: (F,) int, active membrane contacts.
        max_speed: (F,) m/s, fastest membrane vertex (how far from static equilibrium).
    """

    t: np.ndarray
    phase: np.ndarray
    vertices: np.ndarray
    pressure: np.ndarray
    vertex_forces: np.ndarray
    net_wrench: np.ndarray
    servo_force: np.ndarray
    indenter_pose: np.ndarray
    penetration: np.ndarray
    n_contacts: np.ndarray
    max_speed: np.ndarray


@dataclass(frozen=True)
class ReferenceState:
    """The inflated, contact-free membrane that every press starts from.

    Attributes:
        rest_vertices: (M, 3) m, stress-free mesh.
        vertices: (M, 3) m, inflated equilibrium at the reference gauge pressure.
        volume: m^3, enclosed volume of the inflated dome (above the rim plane).
        pressure: Pa, absolute pressure at the reference state.
        gas_constant: Pa*m^3, ``p_abs * (V + V_dead)``, conserved after sealing.
        qpos: (nq_membrane,) membrane joint positions of the reference state.
    """

    rest_vertices: np.ndarray
    vertices: np.ndarray
    volume: float
    pressure: float
    gas_constant: float
    qpos: np.ndarray


def enclosed_volume(vertices: np.ndarray, triangles: np.ndarray, origin: np.ndarray) -> float:
    """Volume, m^3, between an outward-wound dome and its planar rim, ``origin`` on the rim plane.

    Sum of signed tetrahedra ``(a - o) . ((b - o) x (c - o)) / 6``; the rim cap contributes
    nothing because it lies in the plane through ``origin``.
    """
    a, b, c = (vertices[triangles[:, k]] - origin for k in range(3))
    return float(np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0)


def pressure_forces(vertices: np.ndarray, triangles: np.ndarray, gauge: float) -> np.ndarray:
    """(M, 3) N, follower forces of a gauge pressure (Pa) on the outward-wound membrane.

    Each triangle's force ``gauge * area_vector`` is lumped a third to each of its vertices.
    """
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    third = (gauge / 6.0) * np.cross(b - a, c - a)  # (T, 3): gauge * area vector / 3
    forces = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(forces, triangles[:, k], third)
    return forces


def gas_pressure(volume: float, gas_constant: float, dead_volume: float) -> float:
    """Absolute pressure, Pa, of the sealed air at enclosed ``volume`` m^3 (isothermal)."""
    return gas_constant / (volume + dead_volume)


def _barycentric(point: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(3,) barycentric weights of ``point`` projected on triangle abc, clipped to the triangle."""
    e0, e1, ep = b - a, c - a, point - a
    d00, d01, d11 = e0 @ e0, e0 @ e1, e1 @ e1
    d20, d21 = ep @ e0, ep @ e1
    denominator = d00 * d11 - d01 * d01
    w1 = (d11 * d20 - d01 * d21) / denominator
    w2 = (d00 * d21 - d01 * d20) / denominator
    weights = np.clip(np.array([1.0 - w1 - w2, w1, w2]), 0.0, None)
    return weights / weights.sum()


def _rotation_to(direction: np.ndarray) -> np.ndarray:
    """(3, 3) rotation whose third column is the unit vector ``direction``."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _quat_from_matrix(matrix: np.ndarray) -> np.ndarray:
    import mujoco

    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(matrix).ravel())
    return quat


class BubbleSimulation:
    """A soft bubble with one indenter; builds the MuJoCo model and runs presses.

    Args:
        config: the bubble's parameters.
        indenter: the rigid indenter.
        approach: (4, 4) mesh_from_base transform of the indenter's servo base (its +z the
            pressing direction); from `approach_pose`.
    """

    def __init__(self, config: BubbleSimConfig, indenter: Indenter, approach: np.ndarray):
        import mujoco

        approach = np.asarray(approach, dtype=float)
        if approach.shape != (4, 4) or not np.all(np.isfinite(approach)):
            raise ValueError(f"approach: expected a finite (4, 4) transform, got shape {approach.shape}")
        self.config = config
        self.indenter = indenter
        self.rest_vertices, self.triangles, self.rim = config.mesh()
        self.rim_origin = np.array([config.centre[0], config.centre[1], config.rim_z])
        self.model = mujoco.MjModel.from_xml_string(self._xml(approach))
        self.data = mujoco.MjData(self.model)
        flex = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_FLEX, "membrane")
        start = self.model.flex_vertadr[flex]
        self.vertex_body = self.model.flex_vertbodyid[start:start + self.model.flex_vertnum[flex]].copy()
        self.free = np.flatnonzero(self.vertex_body > 0)  # non-pinned vertices
        self.free_dofs = np.concatenate(
            [np.arange(a, a + 3) for a in self.model.body_dofadr[self.vertex_body[self.free]]])
        self.membrane_qpos = np.concatenate(
            [np.arange(a, a + 3) for a in self.model.jnt_qposadr[self.model.body_jntadr[self.vertex_body[self.free]]]])
        self.flex_id = flex
        self.indenter_body = self.model.body("indenter").id
        self.indenter_dofs = np.array([self.model.joint(name).dofadr[0] for name in ("ix", "iy", "iz", "itwist")])
        self.base_rotation = approach[:3, :3]
        self.actuator_ids = np.array([self.model.actuator(name).id for name in ("sx", "sy", "sz", "stwist")])
        self.sparse = bool(mujoco.mj_isSparse(self.model))
        self.gas_constant = None
        self._force_buffer = np.zeros(6)

    def _xml(self, approach: np.ndarray) -> str:
        c = self.config
        points = " ".join(f"{x:.7f}" for x in self.rest_vertices.ravel())
        elements = " ".join(str(int(i)) for i in self.triangles.ravel())
        pins = " ".join(str(int(i)) for i in self.rim)
        area = _mesh_area(self.rest_vertices, self.triangles)
        mass = c.mass_scaling * c.density * c.thickness * area
        quat = _quat_from_matrix(approach[:3, :3])
        pos = approach[:3, 3]
        kp, kpt, m = c.servo_kp, c.servo_kp_twist, c.indenter_mass
        kv = 2.0 * np.sqrt(kp * m)  # critically damped servo
        inertia = 2.0e-5  # kg*m^2, about a 5 cm, 50 g body
        kvt = 2.0 * np.sqrt(kpt * inertia)
        solref = " ".join(str(v) for v in c.solref)
        solimp = " ".join(str(v) for v in c.solimp)
        return f"""<mujoco model="sim-bubble">
  <option integrator="discrete" timestep="{c.timestep}" gravity="0 0 0" cone="elliptic"/>
  <worldbody>
    <flexcomp name="membrane" type="direct" dim="2" point="{points}" element="{elements}"
              radius="{c.contact_radius}" mass="{mass:.6g}">
      <pin id="{pins}"/>
      <edge equality="false"/>
      <elasticity young="{c.young}" poisson="{c.poisson}" thickness="{c.thickness}"
                  elastic2d="stretch" damping="{c.elastic_damping}"/>
      <contact condim="3" solref="{solref}" solimp="{solimp}" selfcollide="none"
               friction="{c.friction} 0.005 0.0001" contype="1" conaffinity="1"/>
    </flexcomp>
    <body name="indenter_base" pos="{pos[0]:.7f} {pos[1]:.7f} {pos[2]:.7f}"
          quat="{quat[0]:.9f} {quat[1]:.9f} {quat[2]:.9f} {quat[3]:.9f}">
      <body name="indenter">
        <inertial pos="0 0 -0.01" mass="{m}" diaginertia="{inertia} {inertia} {inertia}"/>
        <joint name="ix" type="slide" axis="1 0 0"/>
        <joint name="iy" type="slide" axis="0 1 0"/>
        <joint name="iz" type="slide" axis="0 0 1"/>
        <joint name="itwist" type="hinge" axis="0 0 1"/>
        {self.indenter.geoms_xml(c.friction, solref, solimp)}
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="sx" joint="ix" kp="{kp}" kv="{kv:.6g}"/>
    <position name="sy" joint="iy" kp="{kp}" kv="{kv:.6g}"/>
    <position name="sz" joint="iz" kp="{kp}" kv="{kv:.6g}"/>
    <position name="stwist" joint="itwist" kp="{kpt}" kv="{kvt:.6g}"/>
  </actuator>
</mujoco>"""

    def vertices(self) -> np.ndarray:
        """(M, 3) m, current membrane vertex positions (copy)."""
        return self.data.flexvert_xpos.copy()

    def _apply_pressure(self, absolute: float | None) -> float:
        """Set the follower pressure forces for the next step; returns the absolute pressure, Pa."""
        x = self.data.flexvert_xpos
        if absolute is None:
            volume = enclosed_volume(x, self.triangles, self.rim_origin)
            absolute = gas_pressure(volume, self.gas_constant, self.config.dead_volume)
        forces = pressure_forces(x, self.triangles, absolute - self.config.atmospheric)
        self.data.xfrc_applied[self.vertex_body[self.free], :3] = forces[self.free]
        return absolute

    def inflate(self, reference: ReferenceState | None = None) -> ReferenceState:
        """Inflate at the reference gauge pressure, seal, and return the reference state.

        With ``reference`` (from a simulation of the same config) its membrane state is
        restored instead of inflating again.
        """
        import mujoco

        c = self.config
        mujoco.mj_resetData(self.model, self.data)
        if reference is not None:
            if reference.qpos.shape != self.membrane_qpos.shape:
                raise ValueError("reference: membrane state does not fit this simulation's mesh")
            self.data.qpos[self.membrane_qpos] = reference.qpos
            self.gas_constant = reference.gas_constant
            mujoco.mj_forward(self.model, self.data)
            return reference
        # Keep the indenter out of the way while inflating: servo targets stay at zero.
        absolute = c.atmospheric + c.reference_gauge
        for _ in range(int(c.settle_steps)):
            self._apply_pressure(absolute)
            mujoco.mj_step(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        volume = enclosed_volume(self.data.flexvert_xpos, self.triangles, self.rim_origin)
        self.gas_constant = absolute * (volume + c.dead_volume)
        self.data.qvel[:] = 0.0
        return ReferenceState(rest_vertices=self.rest_vertices.copy(), vertices=self.vertices(),
                              volume=volume, pressure=absolute, gas_constant=self.gas_constant,
                              qpos=self.data.qpos[self.membrane_qpos].copy())

    def contact_forces(self) -> tuple[np.ndarray, np.ndarray, float, int]:
        """Contact load on the membrane now.

        Returns:
            vertex_forces: (M, 3) N, contact force on each membrane vertex.
            wrench: (6,) N, N*m, net contact wrench on the membrane about the mesh origin.
            penetration: m, deepest penetration over the active contacts (0 if none).
            count: number of active membrane contacts.
        """
        import mujoco

        m, d = self.model, self.data
        x = d.flexvert_xpos
        vertex_forces = np.zeros_like(x)
        wrench = np.zeros(6)
        penetration, count = 0.0, 0
        elem_start = m.flex_elemadr[self.flex_id]
        for k in range(d.ncon):
            contact = d.contact[k]
            slot = int(np.flatnonzero(contact.flex == self.flex_id)[0]) if self.flex_id in contact.flex else -1
            if slot < 0 or contact.efc_address < 0:
                continue
            mujoco.mj_contactForce(m, d, k, self._force_buffer)
            # Contact-frame force -> world; it acts on the second object along +normal.
            force = contact.frame.reshape(3, 3).T @ self._force_buffer[:3]
            if slot == 0:
                force = -force
            if not np.any(force):
                continue
            count += 1
            penetration = max(penetration, -contact.dist)
            if contact.vert[slot] >= 0:
                vertex_forces[contact.vert[slot]] += force
            else:
                element = m.flex_elem[3 * (elem_start + contact.elem[slot]):][:3]
                weights = self._contact_weights(contact, element)
                vertex_forces[element] += weights[:, None] * force
            wrench[:3] += force
            wrench[3:] += np.cross(contact.pos, force)
        return vertex_forces, wrench, penetration, count

    def step(self, target: np.ndarray) -> None:
        """Advance one step with servo ``target`` (x, y, z m in the base frame, twist rad).

        The air pressure of the current enclosed volume is applied first (needs `inflate`).
        """
        import mujoco

        if self.gas_constant is None:
            raise ValueError("step: inflate() the membrane before stepping")
        self.data.ctrl[self.actuator_ids] = target
        self._apply_pressure(None)
        mujoco.mj_step(self.model, self.data)

    def _contact_weights(self, contact, element: np.ndarray) -> np.ndarray:
        """(3,) share of a flex-element contact carried by each vertex of ``element``.

        Read from MuJoCo's contact Jacobian (its normal row on each free vertex's slide dofs),
        so the split is the one MuJoCo applies; pinned vertices have no dofs and share the
        remainder in proportion to their barycentric weights.
        """
        m, d = self.model, self.data
        row = contact.efc_address
        if self.sparse:
            start, count = d.efc_J_rowadr[row], d.efc_J_rownnz[row]
            jacobian = np.zeros(m.nv)
            jacobian[d.efc_J_colind[start:start + count]] = d.efc_J[start:start + count]
        else:
            jacobian = d.efc_J[row * m.nv:(row + 1) * m.nv]
        normal = contact.frame[:3]
        weights = np.full(3, np.nan)
        for k, vertex in enumerate(element):
            body = self.vertex_body[vertex]
            if body > 0:
                dof = m.body_dofadr[body]
                weights[k] = abs(jacobian[dof:dof + 3] @ normal)
        pinned = np.isnan(weights)
        if pinned.any():
            share = _barycentric(contact.pos, *self.data.flexvert_xpos[element])[pinned]
            remainder = max(0.0, 1.0 - np.nansum(weights))
            weights[pinned] = remainder * share / share.sum() if share.sum() > 0 else remainder / pinned.sum()
        return weights

    def servo_force(self) -> np.ndarray:
        """(3,) N, force the translational servos apply to the indenter, mesh frame."""
        generalized = self.data.qfrc_actuator[self.indenter_dofs[:3]]
        return self.base_rotation @ generalized

    def run_press(self, plan: PressPlan, reference: ReferenceState | None = None,
                  progress=None) -> tuple[ReferenceState, PressResult]:
        """Inflate (or restore ``reference``), run ``plan`` and record every ``frame_every`` step.

        ``progress``: optional callable taking the number of steps just done.
        """
        import mujoco

        reference = self.inflate(reference)
        m, d = self.model, self.data
        targets = plan.servo_targets()
        phases = plan.phase_of_steps()
        records = {key: [] for key in PressResult.__dataclass_fields__}
        for step, target in enumerate(targets):
            self.step(target)
            if progress is not None:
                progress(1)
            if (step + 1) % plan.frame_every:
                continue
            mujoco.mj_forward(m, d)
            vertex_forces, wrench, penetration, count = self.contact_forces()
            pose = np.eye(4)
            pose[:3, :3] = d.xmat[self.indenter_body].reshape(3, 3)
            pose[:3, 3] = d.xpos[self.indenter_body]
            volume = enclosed_volume(d.flexvert_xpos, self.triangles, self.rim_origin)
            pressure = gas_pressure(volume, self.gas_constant, self.config.dead_volume)
            for key, value in (("t", d.time), ("phase", phases[step]), ("vertices", self.vertices()),
                               ("pressure", pressure), ("vertex_forces", vertex_forces),
                               ("net_wrench", wrench), ("servo_force", self.servo_force()),
                               ("indenter_pose", pose), ("penetration", penetration),
                               ("n_contacts", count),
                               ("max_speed", np.abs(d.qvel[self.free_dofs]).max())):
                records[key].append(value)
        return reference, PressResult(**{key: np.asarray(value) for key, value in records.items()})


def _mesh_area(vertices: np.ndarray, triangles: np.ndarray) -> float:
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def approach_pose(reference: np.ndarray, triangles: np.ndarray, vertex: int, standoff: float) -> np.ndarray:
    """(4, 4) mesh_from_base pose of an indenter aimed at ``vertex`` of the reference dome.

    The base sits ``standoff`` m outside the vertex along its outward normal, its +z pointing
    into the bubble.
    """
    from fem import BubbleModel

    normals = BubbleModel(reference, triangles).vertex_normals
    if not 0 <= vertex < len(reference):
        raise ValueError(f"vertex: expected an index in [0, {len(reference)}), got {vertex}")
    pose = np.eye(4)
    pose[:3, :3] = _rotation_to(-normals[vertex])
    pose[:3, 3] = reference[vertex] + standoff * normals[vertex]
    return pose


def simulate_press(config: BubbleSimConfig, indenter: Indenter, plan: PressPlan,
                   reference: ReferenceState | None = None, progress=None):
    """Build the simulation, run one press and return ``(reference, result)``.

    ``reference``: an inflated state of the same config to start from (saves the inflation);
    without it the dome is inflated first and, to aim the indenter, once more without one.
    """
    if reference is None:
        reference = BubbleSimulation(config, indenter, parked_pose(config)).inflate()
    approach = approach_pose(reference.vertices, config.mesh()[1], plan.vertex, plan.standoff)
    return BubbleSimulation(config, indenter, approach).run_press(plan, reference, progress)


def parked_pose(config: BubbleSimConfig) -> np.ndarray:
    """An indenter pose well clear of the membrane, used while inflating."""
    pose = np.eye(4)
    pose[:3, 3] = [config.centre[0], config.centre[1], config.rim_z + config.dome_height + 0.05]
    return pose


def random_plans(reference: np.ndarray, rim: np.ndarray, count: int, rng: np.random.Generator,
                 depth_range: tuple[float, float] = (0.004, 0.008), shear: float = 0.003,
                 twist: float = 0.2, rim_margin: float = 0.45) -> list[PressPlan]:
    """``count`` press plans at random places of the dome's upper part.

    Targets are vertices whose normalised elliptic radius (from the rim ellipse, via the
    reference positions' x, y) is below ``1 - rim_margin``; depth, slide direction and
    twist sign are drawn from ``rng``.
    """
    if count < 1:
        raise ValueError(f"count: expected >= 1, got {count}")
    inner = np.setdiff1d(np.arange(len(reference)), rim)
    xy = reference[:, :2]
    centre = 0.5 * (xy[rim].min(0) + xy[rim].max(0))
    half = 0.5 * (xy[rim].max(0) - xy[rim].min(0))
    rho = np.linalg.norm((xy[inner] - centre) / half, axis=1)
    candidates = inner[rho < 1.0 - rim_margin]
    plans = []
    for _ in range(count):
        angle = rng.uniform(0.0, 2.0 * np.pi)
        plans.append(PressPlan(vertex=int(rng.choice(candidates)),
                               depth=float(rng.uniform(*depth_range)),
                               slide=(float(shear * np.cos(angle)), float(shear * np.sin(angle))),
                               twist=float(twist * rng.choice([-1.0, 1.0]))))
    return plans


__all__ = ["ATMOSPHERIC_PA", "INDENTER_KINDS", "PHASES", "BubbleSimConfig", "BubbleSimulation",
           "Indenter", "PressPlan", "PressResult", "ReferenceState", "approach_pose", "parked_pose",
           "enclosed_volume", "gas_pressure", "pressure_forces", "random_plans", "simulate_press"]

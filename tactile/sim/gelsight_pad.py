"""A GelSight Mini pad as a MuJoCo body: indentation height map by ray casting, contact wrench.

The pad body holds a housing box and the gel box; its site ``<name>_frame`` is the sensor
frame (see ``tactile.gelsight.geometry``). The gel's contact model is one of two
(``GelSightPadConfig.gel_model``):

- ``"box"``: the gel box itself collides. Cheap, but its normal force is MuJoCo's soft contact
  on however many contact points the collision pair produces (a sphere 1, a box face 4 to 8,
  a mesh 1), so it does not follow the contact area.
- ``"taxels"``: a discretised elastic layer (a Winkler foundation). A grid of collision
  spheres ("taxels") fixed in the pad body, their tops on the gel surface ``z = 0``, each
  making at most one contact; the gel box is then only visual. The normal force is the sum
  over taxels of a spring force of each taxel's penetration, so about ``stiffness per area *
  indented volume``: area and depth together, as in an elastic layer.

Rays leave a virtual camera inside the housing, ``camera_distance`` below the gel surface,
through the centre of every height-map cell; where one meets a non-pad geom below the
undeformed surface the object has pressed the gel in.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from tactile.gelsight.geometry import PadGeometry, sample_mask_points
from tactile.reading import TactileReading

SENSOR = "gelsight_mini"
GEL_MODELS = ("box", "taxels")


@dataclass(frozen=True)
class GelSightPadConfig:
    """Geometry and contact parameters of a simulated pad.

    Attributes:
        geometry: image size, pixel scale, gel thickness, height-map stride.
        housing_depth: m, depth of the box behind the gel (the real Mini is about 24 mm deep).
        housing_margin: m, how far the housing sticks out beyond the sensing area on each side.
        camera_distance: m, distance of the ray origin below the gel surface; must lie inside
            the housing.
        contact_threshold: m, indentation above which a cell counts as in contact.
        num_points: contact points sampled from the mask per reading.
        solref, solimp: MuJoCo contact softness of the gel (the gel geom has priority, so its
            values govern every contact it makes). The impedance rises linearly from 0.5 to
            0.9 over 3 mm, a gel that stiffens mildly as it is pressed: 1 N indents it by about
            0.5 mm under a 4 mm sphere, 6 N by about 1.4 mm.
            Sticking friction needs an elliptic cone with a large ``impratio`` and noslip
            iterations in the scene's options (see ``tactile.sim.gelsight_press``).
        friction: (sliding, torsional m, rolling m) coefficients of the gel.
        gel_model: ``"box"`` (the gel box collides; ``solref``/``solimp`` apply) or
            ``"taxels"`` (a grid of collision spheres; ``taxel_*`` apply).
        taxel_spacing: m, pitch of the square taxel grid; the grid covers the sensing area.
        taxel_radius: m, radius of each taxel sphere; with the spacing it sets how far the
            top envelope sags between taxels (``spacing**2 / (4 * radius)`` at the diagonal
            midpoint).
        taxel_solref, taxel_solimp: MuJoCo contact softness of each taxel, in MuJoCo's direct
            form ``solref = (-k, -b)`` with a small constant impedance ``d``: each taxel is then
            a linear spring-damper, at rest a taxel penetrated by ``p`` pushes with
            ``m k / (1 - d) * p`` and damps with about ``m b``, where ``m`` is the effective mass
            of the contacting body (MuJoCo's soft contact scales with it). A small ``d`` keeps
            many simultaneous contacts from stiffening the dynamics beyond ``k / d`` (so the
            explicit damping stays stable at the 0.5 ms step). The defaults are tuned for the
            20 g press indenter: 60 N/m per 0.5 mm taxel (2.4e8 N/m**3 per unit area); 1 N
            indents a 4 mm sphere by 0.48 mm, 6 N by 1.26 mm; 1 N indents a flat 2 x 2 mm
            face by 0.36 mm and an 8 x 8 mm face by 0.06 mm.
    """

    geometry: PadGeometry = field(default_factory=PadGeometry)
    housing_depth: float = 0.02
    housing_margin: float = 0.002
    camera_distance: float = 0.018
    contact_threshold: float = 2e-5
    num_points: int = 64
    solref: tuple[float, float] = (0.003, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.5, 0.9, 0.003, 0.5, 1.0)
    friction: tuple[float, float, float] = (1.0, 0.003, 0.0001)
    gel_model: str = "box"
    taxel_spacing: float = 0.5e-3
    taxel_radius: float = 2e-3
    taxel_solref: tuple[float, float] = (-3000.0, -10.0)
    taxel_solimp: tuple[float, float, float, float, float] = (0.01, 0.01, 0.001, 0.5, 2.0)

    def __post_init__(self):
        if not isinstance(self.geometry, PadGeometry):
            raise ValueError(f"geometry: expected a PadGeometry, got {type(self.geometry).__name__}")
        for name in ("housing_depth", "housing_margin", "camera_distance", "contact_threshold"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: expected a non-negative length in m, got {value!r}")
        depth = self.geometry.gel_thickness + self.housing_depth
        if not self.geometry.gel_thickness < self.camera_distance < depth:
            raise ValueError(f"camera_distance: expected between the gel thickness and {depth} m "
                             f"(inside the housing), got {self.camera_distance}")
        if isinstance(self.num_points, bool) or not isinstance(self.num_points, (int, np.integer)) \
                or self.num_points < 0:
            raise ValueError(f"num_points: expected a non-negative integer, got {self.num_points!r}")
        if self.gel_model not in GEL_MODELS:
            raise ValueError(f"gel_model: expected one of {GEL_MODELS}, got {self.gel_model!r}")
        for name in ("taxel_spacing", "taxel_radius"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"{name}: expected a positive length in m, got {value!r}")
        if not self.taxel_radius <= self.geometry.gel_thickness:
            raise ValueError(f"taxel_radius: expected at most the gel thickness {self.geometry.gel_thickness} m, "
                             f"got {self.taxel_radius}")
        if not self.taxel_spacing <= self.taxel_radius:
            raise ValueError(f"taxel_spacing: expected at most the taxel radius {self.taxel_radius} m (else the "
                             f"gel surface sags by more than a quarter radius between taxels), got {self.taxel_spacing}")
        width, height = self.geometry.size
        if self.taxel_spacing > min(width, height) / 2:
            raise ValueError(f"taxel_spacing: expected at most half the sensing area's height, got {self.taxel_spacing}")
        for name, length in (("solref", 2), ("solimp", 5), ("taxel_solref", 2), ("taxel_solimp", 5)):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.shape != (length,) or not np.all(np.isfinite(value)):
                raise ValueError(f"{name}: expected {length} finite MuJoCo parameters, got {getattr(self, name)!r}")

    def taxel_centres(self) -> np.ndarray:
        """(T, 3) float64, m: taxel sphere centres in the sensor frame, a grid of pitch
        ``taxel_spacing`` centred on the sensing area, tops at ``z = 0``."""
        width, height = self.geometry.size
        axes = []
        for extent in (width, height):
            count = int(np.floor(extent / self.taxel_spacing + 1e-9)) + 1
            axes.append((np.arange(count) - (count - 1) / 2) * self.taxel_spacing)
        x, y = np.meshgrid(*axes, indexing="xy")
        return np.stack([x.ravel(), y.ravel(), np.full(x.size, -self.taxel_radius)], axis=1)


def attach_gelsight_pad(parent, name: str, config: GelSightPadConfig | None = None,
                        pos=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0)):
    """Add a pad body to a ``mujoco.MjSpec`` body (a gripper finger, or the world body).

    Args:
        parent: ``mujoco.MjsBody`` to attach to.
        name: prefix of the new body, geoms and site: ``name``, ``name_gel``, ``name_housing``,
            ``name_frame``; with the taxel gel also ``name_taxel<i>`` (in geom group 3, hidden
            by default), and ``name_gel`` does not collide.
        config: pad parameters (defaults: the published sensor).
        pos: (3,) m, sensor-frame origin (gel surface centre) in the parent frame.
        quat: (4,) w, x, y, z orientation of the sensor frame in the parent; ``+z`` of the
            sensor frame points out of the gel.

    Returns:
        The new ``mujoco.MjsBody``.
    """
    config = config or GelSightPadConfig()
    if not isinstance(name, str) or not name:
        raise ValueError(f"name: expected a non-empty string, got {name!r}")
    width, height = config.geometry.size
    thickness = config.geometry.gel_thickness
    body = parent.add_body(name=name, pos=list(pos), quat=list(quat))
    gel = body.add_geom(name=f"{name}_gel", type=mujoco.mjtGeom.mjGEOM_BOX,
                        size=[width / 2, height / 2, thickness / 2], pos=[0, 0, -thickness / 2],
                        rgba=[0.8, 0.8, 0.75, 1], condim=6, priority=1, friction=list(config.friction),
                        solref=list(config.solref), solimp=list(config.solimp), mass=0.005)
    if config.gel_model == "taxels":
        gel.contype = 0
        gel.conaffinity = 0
        for i, centre in enumerate(config.taxel_centres()):
            body.add_geom(name=f"{name}_taxel{i}", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                          size=[config.taxel_radius, 0, 0], pos=centre.tolist(), group=3,
                          rgba=[0.8, 0.8, 0.75, 0.3], condim=4, priority=1, friction=list(config.friction),
                          solref=list(config.taxel_solref), solimp=list(config.taxel_solimp), mass=0.0)
    margin = config.housing_margin
    body.add_geom(name=f"{name}_housing", type=mujoco.mjtGeom.mjGEOM_BOX,
                  size=[width / 2 + margin, height / 2 + margin, config.housing_depth / 2],
                  pos=[0, 0, -thickness - config.housing_depth / 2], rgba=[0.15, 0.15, 0.15, 1],
                  mass=0.02)
    body.add_site(name=f"{name}_frame", pos=[0, 0, 0], size=[0.001, 0, 0])
    return body


@dataclass(frozen=True)
class PadFrame:
    """One simulated pad measurement.

    Attributes:
        height_map: (R, C) float64, m, gel indentation over the height-map grid (>= 0).
        mask: (R, C) bool, cells indented by more than the contact threshold.
        points: (N, 3) float64, m, contact points sampled from the mask, sensor frame.
        wrench: (6,) float64, N and N*m, load on the pad in the sensor frame.
        pose: (4, 4) float64, world_from_sensor.
    """

    height_map: np.ndarray
    mask: np.ndarray
    points: np.ndarray
    wrench: np.ndarray
    pose: np.ndarray

    def reading(self, timestamp: float = 0.0) -> TactileReading:
        """The frame as a ``TactileReading`` (no pressure field)."""
        return TactileReading(SENSOR, self.points, self.wrench, None, self.pose, timestamp)


def frame_from_height_map(height_map, wrench, config: GelSightPadConfig, rng: np.random.Generator,
                          pose=None) -> PadFrame:
    """Mask and contact points from a height map: the code path shared by every pad user.

    Args:
        height_map: (R, C) m, indentation on ``config.geometry.grid_shape``.
        wrench: (6,) N, N*m, load on the pad in the sensor frame.
        config: pad parameters.
        rng: picks the ``config.num_points`` contact points from the mask.
        pose: (4, 4) world_from_sensor; identity when None.

    Returns:
        A ``PadFrame``. Points are where the camera ray of each chosen cell meets the
        indented surface: ``(x, y) * (D - h) / D, z = -h`` with D the camera distance.
    """
    height_map = np.asarray(height_map, dtype=np.float64)
    if height_map.shape != config.geometry.grid_shape:
        raise ValueError(f"height_map: expected shape {config.geometry.grid_shape} in m, got {height_map.shape}")
    if not np.all(np.isfinite(height_map)) or np.any(height_map < 0):
        raise ValueError("height_map: expected finite, non-negative indentations in m")
    wrench = np.asarray(wrench, dtype=np.float64)
    if wrench.shape != (6,) or not np.all(np.isfinite(wrench)):
        raise ValueError(f"wrench: expected a finite (6,) array in N and N*m, got shape {wrench.shape}")
    mask = height_map > config.contact_threshold
    scale = (config.camera_distance - height_map) / config.camera_distance
    xyz = np.concatenate([config.geometry.grid_xy() * scale[..., None], -height_map[..., None]], axis=-1)
    points = sample_mask_points(mask, xyz, config.num_points, rng)
    pose = np.eye(4) if pose is None else np.asarray(pose, dtype=np.float64)
    return PadFrame(height_map, mask, points, wrench, pose)


class GelSightPad:
    """Reads a pad attached with ``attach_gelsight_pad`` in a compiled model, by name."""

    def __init__(self, model: mujoco.MjModel, name: str, config: GelSightPadConfig | None = None):
        self.config = config or GelSightPadConfig()
        self.model = model
        try:
            self.body_id = model.body(name).id
            self.site_id = model.site(f"{name}_frame").id
        except KeyError as error:
            raise ValueError(f"name: no GelSight pad called {name!r} in the model") from error
        grid = self.config.geometry.grid_xy().reshape(-1, 2)
        camera = self.config.camera_distance
        directions = np.concatenate([grid, np.full((len(grid), 1), camera)], axis=1)
        self._directions = directions / np.linalg.norm(directions, axis=1, keepdims=True)  # (K, 3) sensor frame
        self._rays_world = np.empty(self._directions.size)
        self._geom_ids = np.empty(len(grid), dtype=np.int32)
        self._distances = np.empty(len(grid))
        # Rays reach a gel thickness beyond the gel plane: the height map needs only what lies
        # below it, `surface_depths` also the gaps next to a contact.
        self._cutoff = float(np.max((camera + self.config.geometry.gel_thickness) / self._directions[:, 2]))

    def pose(self, data: mujoco.MjData) -> np.ndarray:
        """(4, 4) float64: world_from_sensor at the current state."""
        pose = np.eye(4)
        pose[:3, :3] = data.site_xmat[self.site_id].reshape(3, 3)
        pose[:3, 3] = data.site_xpos[self.site_id]
        return pose

    def surface_depths(self, data: mujoco.MjData) -> np.ndarray:
        """(R, C) float64, m: how far below the gel plane the first surface along each camera ray
        lies (negative above it, -inf where the ray meets nothing up to a gel thickness above)."""
        rotation = data.site_xmat[self.site_id].reshape(3, 3)
        camera = self.config.camera_distance
        origin = data.site_xpos[self.site_id] - camera * rotation[:, 2]
        self._rays_world[:] = (self._directions @ rotation.T).ravel()
        mujoco.mj_multiRay(self.model, data, origin, self._rays_world, None, 1, self.body_id,
                           self._geom_ids, self._distances, None, len(self._distances), self._cutoff)
        depth = np.where(self._distances >= 0, camera - self._distances * self._directions[:, 2], -np.inf)
        depth[depth < -self.config.geometry.gel_thickness] = -np.inf  # the cutoff reaches that far only at the corners
        return depth.reshape(self.config.geometry.grid_shape)

    def height_map(self, data: mujoco.MjData) -> np.ndarray:
        """(R, C) float64, m: indentation along each camera ray, clipped to [0, gel thickness]."""
        return np.clip(self.surface_depths(data), 0.0, self.config.geometry.gel_thickness)

    def wrench(self, data: mujoco.MjData) -> np.ndarray:
        """(6,) float64: force (N) and torque about the sensor origin (N*m) that contacts
        apply to the pad's geoms, in the sensor frame."""
        rotation = data.site_xmat[self.site_id].reshape(3, 3)
        origin = data.site_xpos[self.site_id]
        if data.ncon == 0:
            return np.zeros(6)
        contacts = data.contact
        body_of = self.model.geom_bodyid
        on_geom1 = body_of[contacts.geom1] == self.body_id
        index = np.flatnonzero(on_geom1 != (body_of[contacts.geom2] == self.body_id))
        if self.model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC:
            # Elliptic cones store each contact's force in its own frame, row by row, in efc_force
            # (what mj_contactForce returns); read them all at once (the taxel gel makes hundreds).
            address, dim = contacts.efc_address[index], contacts.dim[index]
            index, address, dim = index[address >= 0], address[address >= 0], dim[address >= 0]
            local = np.zeros((len(index), 6))
            for j in range(6):
                rows = dim > j
                local[rows, j] = data.efc_force[address[rows] + j]
        else:
            local = np.zeros((len(index), 6))
            for row, i in enumerate(index):
                mujoco.mj_contactForce(self.model, data, int(i), local[row])
        frames = contacts.frame[index].reshape(-1, 3, 3)  # rows: normal (geom1 -> geom2), tangents
        sign = np.where(on_geom1[index], -1.0, 1.0)[:, None]  # local is the force on geom2
        f_world = sign * np.einsum("nij,ni->nj", frames, local[:, :3])
        t_world = sign * np.einsum("nij,ni->nj", frames, local[:, 3:])
        force = f_world.sum(axis=0)
        torque = (np.cross(contacts.pos[index] - origin, f_world) + t_world).sum(axis=0)
        return np.concatenate([rotation.T @ force, rotation.T @ torque])

    def frame(self, data: mujoco.MjData, rng: np.random.Generator) -> PadFrame:
        """Height map, mask, contact points and wrench at the current state (call after
        ``mj_forward`` or ``mj_step``)."""
        return frame_from_height_map(self.height_map(data), self.wrench(data), self.config, rng,
                                     self.pose(data))

    def read(self, data: mujoco.MjData, rng: np.random.Generator) -> TactileReading:
        """The current state as a ``TactileReading`` stamped with ``data.time``."""
        return self.frame(data, rng).reading(float(data.time))

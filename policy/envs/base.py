"""The common TARS manipulation environment: robot, sensors, control loop and observations.

A task subclass adds its bodies (``_build_task``), places them at reset (``_reset_task``) and
says what is grasped, how far the task has progressed and when it has succeeded. Everything
is reached by name in the compiled model.

Timing: physics at ``ControlConfig.timestep`` (2 ms), ``substeps`` (10) physics steps per
action, so actions come at 50 Hz; the arm's joint command moves linearly from the last
action's to this one's over the substeps, with velocity feed-forward (see
``RobotConfig.servo_lead``). Episodes end (``terminated``) on success; the time limit is
gymnasium's ``TimeLimit`` set at registration, whose length the env is told as ``horizon``.

Action: (5,) float32 in [-1, 1], ``[dx, dy, dz, dyaw, gripper]`` (see ``policy.envs.control``).

Reward: a step that does not succeed pays the shaping, in [0, 1]::

    (reach + 0.5 * pads + 2 * progress * both) / 4

with ``reach = 1 - tanh(10 d)`` (d, m, from the TCP to the grasp point), ``pads`` the number
of pads (0-2) touching the grasped body, ``both`` whether both do and ``progress`` the task's
progress in [0, 1] (see ``policy.envs.tasks``; Pick and Place also pays for letting go on
the goal). The step that succeeds pays 1 for itself and every step left of the horizon,
``horizon - t`` for step index ``t`` (0-based), and ends the episode. Since no other step pays
more than 1, succeeding now is worth more than anything the remaining steps could collect,
discounted or not: holding just short of success never pays.

Observation (a dict; ``obs_mode="state"`` keeps only the first two keys):

- ``state`` (46,) float64, privileged, laid out by ``STATE_LAYOUT``: arm joints (rad, rad/s),
  finger openings (m), TCP position (m) and quaternion, the two pad centres (m), object
  (or handle) position, quaternion, linear and angular velocity (m/s, rad/s), goal (m),
  drawer or door joint (m or rad, 0 for free objects), normal force on each pad (N).
- ``proprio`` (21,) float64, the first 21 entries of ``state`` (``PROPRIO_KEYS``).
- ``cloud`` (N, 3) float64 m, world frame; ``cloud_features`` (N, 2) float32 one-hot
  [visual, tactile]; ``cloud_mask`` (N,) int8, 0 on empty tactile slots
  (see ``policy.envs.cloud``).
- ``tactile_points`` (2, K, 3) float64 m, each pad's contact points in its sensor frame,
  ``tactile_mask`` (2, K) int8 (K = ``GelSightPadConfig.num_points``, 64), and
  ``tactile_wrench`` (2, 6) N, N*m, left pad first.

``tactile_source="gelsight"`` (full mode only; the state mode rejects it) reads each pad through
the sensor model instead of the ray-cast geometry (``tactile.sim.gelsight_sensing``): its image
is rendered from the indentation the CNN's taxel gel would show under the simulator's force
(``tactile.sim.gel_law``), contact points come from that image against a reference image
captured at every reset (on the gel plane, ``z = 0``), ``tactile_wrench`` from the wrench CNN;
``state``'s pad forces stay the simulator's.

``info`` carries ``is_success`` (plain data only, so the episode's infos compare and copy
like any gymnasium info). In full mode ``env.unwrapped.readings`` holds the two pads'
``TactileReading``s of the latest observation.

Randomness: ``reset(seed=s)`` seeds the task's generator (placements, goals: ``np_random``)
and, from a spawned child of ``SeedSequence(s)``, a separate sensor-noise generator (the
tactile contact points, the cloud's sampling, the GelSight source's image noise), so a seed
fixes the episode whatever the observation mode, also over later unseeded resets.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import mujoco
import numpy as np

from policy.envs.cloud import CloudConfig, DepthCamera, visuo_tactile_cloud
from policy.envs.control import ACTION_DIM, GRIPPER, ControlConfig, EndEffectorController, validate_action
from policy.envs.fixtures import add_table
from policy.envs.robot import FINGERS, FLANGE, JOINTS, PADS, TCP, RobotConfig, add_robot
from tactile import TactileReading
from tactile.sim.gelsight_pad import GelSightPad, frame_from_height_map

STATE_LAYOUT = (
    ("joint_pos", 6), ("joint_vel", 6), ("gripper", 2), ("tcp_pos", 3), ("tcp_quat", 4),
    ("pad_pos", 6), ("object_pos", 3), ("object_quat", 4), ("object_vel", 6), ("goal", 3),
    ("articulation", 1), ("pad_force", 2),
)
PROPRIO_KEYS = ("joint_pos", "joint_vel", "gripper", "tcp_pos", "tcp_quat")
CONTACT_FORCE = 0.05  # N, normal force above which a pad counts as touching
HOME_POS = (0.45, 0.0, 0.25)  # m, TCP at reset
HOME_QUAT = (0.0, 1.0, 0.0, 0.0)  # tool z pointing down, tool x along world x
HOME_SEED = (np.pi, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0)  # rad, IK seed of the home pose
SETTLE_TIME = 0.2  # s of physics after placing the objects, before the first observation
REACH_SCALE = 10.0  # 1/m, of the reaching term 1 - tanh(REACH_SCALE * d)
TACTILE_SOURCES = ("oracle", "gelsight")  # pad readings from the ray-cast geometry, or from the sensor model


def state_slices() -> dict[str, slice]:
    """Name -> slice of the privileged ``state`` vector."""
    slices, start = {}, 0
    for name, size in STATE_LAYOUT:
        slices[name] = slice(start, start + size)
        start += size
    return slices


STATE = state_slices()
STATE_DIM = sum(size for _, size in STATE_LAYOUT)
PROPRIO_DIM = sum(size for name, size in STATE_LAYOUT if name in PROPRIO_KEYS)


@dataclass(frozen=True)
class Placement:
    """Where a task's object or fixture is put at reset: centre (2,) m, uniform +-``xy`` m
    in x and y and +-``yaw`` rad about z."""

    centre: tuple = (0.5, 0.0)
    xy: float = 0.15
    yaw: float = np.pi / 4

    def sample(self, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        """((2,) m position, yaw rad)."""
        return np.asarray(self.centre) + rng.uniform(-self.xy, self.xy, size=2), float(rng.uniform(-self.yaw, self.yaw))


class TarsEnv(gym.Env):
    """Base class of the four tasks (not registered itself).

    ``horizon``: steps of the time limit (default: the task's registered
    ``max_episode_steps``); the succeeding step is paid for the steps left of it. Pass the
    same value as ``max_episode_steps`` when overriding the time limit in ``gymnasium.make``.
    ``tactile_source``: one of ``TACTILE_SOURCES`` (see the module docstring).
    ``gelsight_model``: with the GelSight source, a folder holding another wrench CNN and its
    adjustment (`tars train gelsight --out`) to read the pads with instead of ``data/gelsight``.
    """

    default_horizon = 100

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}  # one frame per action

    def __init__(self, obs_mode: str = "full", cloud: CloudConfig | None = None,
                 control: ControlConfig | None = None, robot: RobotConfig | None = None,
                 render_mode: str | None = None, horizon: int | None = None,
                 tactile_source: str = "oracle", gelsight_model=None):
        if obs_mode not in ("full", "state"):
            raise ValueError(f"obs_mode: expected 'full' or 'state', got {obs_mode!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        if not isinstance(tactile_source, str) or tactile_source not in TACTILE_SOURCES:
            raise ValueError(f"tactile_source: expected one of {TACTILE_SOURCES}, got {tactile_source!r}")
        if tactile_source != "oracle" and obs_mode != "full":
            raise ValueError(f"tactile_source: {tactile_source!r} needs obs_mode='full' (the state observation "
                             f"has no tactile readings), got obs_mode={obs_mode!r}")
        if gelsight_model is not None and tactile_source != "gelsight":
            raise ValueError(f"gelsight_model: only the 'gelsight' tactile source reads a wrench CNN, got "
                             f"tactile_source={tactile_source!r} with gelsight_model={str(gelsight_model)!r}")
        horizon = self.default_horizon if horizon is None else horizon
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"horizon: expected a positive integer (the time limit, steps), got {horizon!r}")
        self.obs_mode = obs_mode
        self.render_mode = render_mode
        self.horizon = int(horizon)
        self.cloud_config = cloud or CloudConfig()
        self.control_config = control or ControlConfig()
        self.robot_config = robot or RobotConfig()
        spec = mujoco.MjSpec()
        spec.compiler.degree = False
        spec.option.timestep = self.control_config.timestep
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = 10.0
        add_table(spec)
        add_robot(spec, self.robot_config)
        self._build_task(spec)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.controller = EndEffectorController(self.model, self.control_config)
        self.pads = tuple(GelSightPad(self.model, name, self.robot_config.pad) for name in PADS)
        self.camera = DepthCamera(self.model, self.cloud_config) if obs_mode == "full" else None
        self.tactile_source = tactile_source
        self._gelsight = None
        if tactile_source == "gelsight":
            from tactile.gelsight.pipeline import GelSightPipeline  # torch and OpenCV: only for this source
            from tactile.sim.gelsight_sensing import GelSightSensing

            pipeline = None
            if gelsight_model is not None:
                pad = self.robot_config.pad
                try:
                    pipeline = GelSightPipeline.from_folder(gelsight_model, geometry=pad.geometry,
                                                            num_points=pad.num_points)
                except ValueError as error:
                    raise ValueError(f"gelsight_model: {error}") from None
            self._gelsight = GelSightSensing(self.pads, pipeline=pipeline)
        self._arm_qpos = np.array([self.model.joint(n).qposadr[0] for n in JOINTS])
        self._arm_dof = np.array([self.model.joint(n).dofadr[0] for n in JOINTS])
        self._finger_qpos = np.array([self.model.joint(n).qposadr[0] for n in FINGERS])
        self._arm_act = np.array([self.model.actuator(n).id for n in JOINTS])
        self._finger_act = np.array([self.model.actuator(n).id for n in FINGERS])
        self._tcp = self.model.site(TCP).id
        self._pad_sites = [self.model.site(f"{n}_frame").id for n in PADS]
        self._pad_bodies = [self.model.body(n).id for n in PADS]
        self.home_q = self.controller.solve(HOME_SEED, np.array(HOME_POS), np.array(HOME_QUAT), 300)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), dtype=np.float32)
        self.observation_space = self._make_observation_space()
        self._is_gripper = np.zeros(self.model.nbody, dtype=bool)  # body id -> part of the gripper
        self._is_gripper[[self.model.body(n).id for n in (FLANGE,) + FINGERS + PADS]] = True
        self.readings: tuple[TactileReading, ...] | None = None
        self._noise_rng: np.random.Generator | None = None
        self._elapsed = 0  # steps since the last reset

    def _make_observation_space(self) -> gym.spaces.Dict:
        inf = np.inf
        spaces = {"state": gym.spaces.Box(-inf, inf, (STATE_DIM,), dtype=np.float64),
                  "proprio": gym.spaces.Box(-inf, inf, (PROPRIO_DIM,), dtype=np.float64)}
        if self.obs_mode == "full":
            n, k = self.cloud_config.num_points, self.robot_config.pad.num_points
            spaces.update({
                "cloud": gym.spaces.Box(-inf, inf, (n, 3), dtype=np.float64),
                "cloud_features": gym.spaces.Box(0.0, 1.0, (n, 2), dtype=np.float32),
                "cloud_mask": gym.spaces.MultiBinary(n),
                "tactile_points": gym.spaces.Box(-inf, inf, (2, k, 3), dtype=np.float64),
                "tactile_mask": gym.spaces.MultiBinary((2, k)),
                "tactile_wrench": gym.spaces.Box(-inf, inf, (2, 6), dtype=np.float64),
            })
        return gym.spaces.Dict(spaces)

    # --- task hooks -------------------------------------------------------------------------

    def _build_task(self, spec: mujoco.MjSpec) -> None:
        """Add the task's bodies to ``spec``."""
        raise NotImplementedError

    def _reset_task(self, rng: np.random.Generator) -> None:
        """Place the task's bodies (qpos or static body poses) before ``mj_forward``."""
        raise NotImplementedError

    def _grasped_body(self) -> int:
        """Id of the body the pads must hold (the object, or the body carrying the handle)."""
        raise NotImplementedError

    def _object_pose(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The grasped thing: position (3,) m, quaternion (4,), velocity (6,) m/s and rad/s."""
        raise NotImplementedError

    def _goal(self) -> np.ndarray:
        """(3,) m, the task's goal position (the object's start for tasks without one)."""
        raise NotImplementedError

    def _articulation(self) -> float:
        """Drawer (m) or door (rad) joint value; 0 for free objects."""
        return 0.0

    def _progress(self) -> float:
        """Task progress in [0, 1] (lift height, distance to goal, opening)."""
        raise NotImplementedError

    def _success(self, both_contact: bool) -> bool:
        """Whether the task is done; ``both_contact``: both pads touch the grasped body."""
        raise NotImplementedError

    # --- physics and observation -------------------------------------------------------------

    def grasped_body(self) -> int:
        """Id of the body the pads must hold (the object, or the body carrying the handle)."""
        return self._grasped_body()

    def pad_forces(self) -> np.ndarray:
        """(2,) N, normal force the contacts press into each pad (left, right)."""
        return np.array([max(0.0, -pad.wrench(self.data)[2]) for pad in self.pads])

    def _gripper_in_contact(self) -> bool:
        """Whether any part of the gripper touches anything."""
        return bool(self.data.ncon) and bool(np.any(self._is_gripper[self._contact_bodies()]))

    def gripper_touching(self, body: int) -> bool:
        """Whether any part of the gripper (palm, fingers, pads) has a contact with ``body``."""
        pairs = self._contact_bodies()
        gripper = self._is_gripper[pairs]
        return bool(np.any((gripper[:, 0] & (pairs[:, 1] == body)) | (gripper[:, 1] & (pairs[:, 0] == body))))

    def pads_touching(self, body: int) -> np.ndarray:
        """(2,) bool: whether each pad (left, right) has a contact with a geom of ``body``."""
        pairs = self._contact_bodies()  # (ncon, 2)
        return np.array([np.any(((pairs[:, 0] == pad) & (pairs[:, 1] == body))
                                | ((pairs[:, 0] == body) & (pairs[:, 1] == pad))) for pad in self._pad_bodies])

    def _contact_bodies(self) -> np.ndarray:
        """(ncon, 2) int: the bodies of the two geoms of every active contact."""
        return self.model.geom_bodyid[self.data.contact.geom.reshape(-1, 2)]

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured TCP ((3,) m, (3, 3) rotation) in the world."""
        return self.data.site_xpos[self._tcp].copy(), self.data.site_xmat[self._tcp].reshape(3, 3).copy()

    def _read_pad(self, index: int, rng: np.random.Generator) -> TactileReading:
        """Pad ``index``'s reading. The gel can only be indented by a geom that penetrates it,
        which MuJoCo reports as a contact, so a pad without contacts reads no contact without
        casting its rays (the same frame the rays would give); with the GelSight source it reads
        its reference image against itself, without rendering (see
        ``tactile.sim.gelsight_sensing``)."""
        pad, body = self.pads[index], self._pad_bodies[index]
        touching = bool(np.any(self._contact_bodies() == body))
        if self._gelsight is not None:
            if touching:
                return self._gelsight.read(index, self.data, rng)
            return self._gelsight.read_untouched(index, self.data)
        if touching:
            return pad.read(self.data, rng)
        empty = np.zeros(pad.config.geometry.grid_shape)
        frame = frame_from_height_map(empty, np.zeros(6), pad.config, rng, pad.pose(self.data))
        return frame.reading(float(self.data.time))

    def _state(self, pad_force: np.ndarray) -> np.ndarray:
        data = self.data
        tcp_quat = np.empty(4)
        mujoco.mju_mat2Quat(tcp_quat, data.site_xmat[self._tcp])
        obj_pos, obj_quat, obj_vel = self._object_pose()
        parts = [data.qpos[self._arm_qpos], data.qvel[self._arm_dof], data.qpos[self._finger_qpos],
                 data.site_xpos[self._tcp], tcp_quat, data.site_xpos[self._pad_sites].ravel(),
                 obj_pos, obj_quat, obj_vel, self._goal(), [self._articulation()], pad_force]
        return np.concatenate(parts).astype(np.float64)

    def _observation(self, pad_force: np.ndarray) -> dict:
        state = self._state(pad_force)
        obs = {"state": state, "proprio": state[:PROPRIO_DIM].copy()}
        if self.obs_mode == "full":
            rng = self._noise_rng
            self.readings = tuple(self._read_pad(i, rng) for i in range(len(self.pads)))
            k = self.robot_config.pad.num_points
            points = np.zeros((2, k, 3))
            mask = np.zeros((2, k), dtype=np.int8)
            for i, reading in enumerate(self.readings):
                points[i, :len(reading.points)] = reading.points
                mask[i, :len(reading.points)] = 1
            visual, _ = self.camera.points(self.data)
            cloud, features, cloud_mask, _ = visuo_tactile_cloud(visual, self.readings, self.cloud_config, rng)
            obs.update({"cloud": cloud, "cloud_features": features, "cloud_mask": cloud_mask.astype(np.int8),
                        "tactile_points": points, "tactile_mask": mask,
                        "tactile_wrench": np.stack([r.wrench for r in self.readings])})
        return obs

    def _shaping(self, contact: np.ndarray) -> float:
        """The reward of a step that does not succeed, in [0, 1] (see the module docstring);
        ``contact`` (2,) bool: each pad touches the grasped body."""
        grasp_pos = self._object_pose()[0]
        reach = 1.0 - np.tanh(REACH_SCALE * np.linalg.norm(grasp_pos - self.data.site_xpos[self._tcp]))
        progress = 2.0 * self._progress() * float(contact.all())
        return float(reach + 0.5 * contact.sum() + progress) / 4.0

    def _reward(self, contact: np.ndarray, success: bool, step_index: int) -> float:
        """The shaping, or on success 1 for step ``step_index`` (0-based) and each later step
        of the horizon."""
        if success:
            return float(max(self.horizon - step_index, 1))
        return self._shaping(contact)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or self._noise_rng is None:
            self._noise_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
        if self._gelsight is not None:
            self._gelsight.capture_references(self._noise_rng)  # the gripper is open: the gel untouched
        self._elapsed = 0
        model, data = self.model, self.data
        mujoco.mj_resetData(model, data)
        data.qpos[self._arm_qpos] = self.home_q
        data.ctrl[self._arm_act] = self.home_q
        opening = self.robot_config.finger_range[1]
        data.qpos[self._finger_qpos] = opening
        data.ctrl[self._finger_act] = opening
        self._reset_task(self.np_random)
        mujoco.mj_forward(model, data)
        self.controller.reset(self.home_q, HOME_POS, HOME_QUAT)
        mujoco.mj_step(model, data, nstep=int(round(SETTLE_TIME / model.opt.timestep)))
        self._after_settle()
        pad_force = self.pad_forces()
        return self._observation(pad_force), {"is_success": False}

    def _after_settle(self) -> None:
        """Record what the task measures progress from (called once the scene has settled)."""

    def step(self, action):
        action = validate_action(action)
        low, high = self.robot_config.finger_range
        self.data.ctrl[self._finger_act] = high + (low - high) * (action[GRIPPER] + 1.0) / 2.0
        self._drive_arm(action)
        contact = self.pads_touching(self._grasped_body())
        success = self._success(bool(contact.all()))
        obs = self._observation(self.pad_forces())
        reward = self._reward(contact, success, self._elapsed)
        self._elapsed += 1
        return obs, reward, success, False, {"is_success": bool(success)}

    def _drive_arm(self, action: np.ndarray) -> None:
        """One control period of physics: the controller turns ``action`` (5,) and the measured
        TCP into a joint command, which the servos are driven to along a linear ramp from the
        previous command, with the command's velocity fed forward."""
        tcp_quat = np.empty(4)
        mujoco.mju_mat2Quat(tcp_quat, self.data.site_xmat[self._tcp])
        previous = self.controller.q_command
        q, velocity = self.controller.step(action, self.data.site_xpos[self._tcp].copy(), tcp_quat,
                                           self._gripper_in_contact())
        feedforward = self.robot_config.servo_lead * velocity
        substeps = self.control_config.substeps
        for k in range(1, substeps + 1):
            self.data.ctrl[self._arm_act] = previous + (k / substeps) * (q - previous) + feedforward
            mujoco.mj_step(self.model, self.data)

    def render(self):
        """(H, W, 3) uint8 ray-cast picture of the scene with ``render_mode="rgb_array"``;
        None without a render mode (gymnasium's convention)."""
        if self.render_mode is None:
            return None
        from policy.envs.render import render_scene

        return render_scene(self.model, self.data)

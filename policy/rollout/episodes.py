"""Running seeded episodes: one at a time here, or spread over Ray actors.

An episode is fixed by (task, seed, policy): the environment is reset with the seed and a
deterministic policy gives the same actions, so a local run and a Ray run of the same seeds
give the same episodes (a test checks it). Each `Episode` keeps the privileged state of every
step (teachers' input, and what the task checks are computed from), the actions and rewards.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from policy.envs.base import CONTACT_FORCE, STATE

RISE = 0.01  # m above its resting height at which a lifted object counts as rising


@dataclass(frozen=True)
class PolicySpec:
    """What to run, by name, so that a worker process can build it: ``"scripted"``, a teacher
    path or a student folder (`policy.policies.load_policy`), acting deterministically or
    sampling; a student reads ``downsample`` times fewer cloud points (the DS test) and its
    pads through ``tactile_source`` (`policy.envs.base.TACTILE_SOURCES`), the GelSight source with
    the wrench CNN folder ``gelsight_model`` if given; ``object_name``, if given, replaces the
    task's training object (`policy.envs.objects`; Lift and PickPlace)."""

    name: str
    deterministic: bool = True
    downsample: int = 1
    tactile_source: str = "oracle"
    object_name: str | None = None
    gelsight_model: str | None = None

    def build(self, env):
        from policy.policies import load_policy

        return load_policy(self.name, env, deterministic=self.deterministic)

    def environment(self) -> tuple[str, dict]:
        """(observation mode, environment keywords) the policy needs: the privileged state for
        the scripted controllers and teachers, full mode with its cloud for a student."""
        from policy.envs.objects import get_object
        from policy.student.student import is_student_folder, student_environment

        chosen = {}
        if self.object_name is not None:
            get_object(self.object_name)  # an unknown name fails here, naming the catalogue
            chosen = {"object_name": self.object_name}
        if self.gelsight_model is not None:
            from tactile.gelsight.pipeline import check_model_folder

            try:
                check_model_folder(self.gelsight_model)
            except ValueError as error:
                raise ValueError(f"gelsight_model: {error}") from None
        if self.name != "scripted" and is_student_folder(self.name):
            obs_mode, kwargs = student_environment(self.name, self.downsample, self.tactile_source,
                                                   self.gelsight_model)
            return obs_mode, {**kwargs, **chosen}
        if self.downsample != 1 or self.tactile_source != "oracle" or self.gelsight_model is not None:
            raise ValueError(f"downsample, tactile_source, gelsight_model: only a student reads a cloud and the pads; "
                             f"{self.name!r} is not a student folder")
        return "state", chosen


@dataclass(frozen=True)
class Episode:
    """One finished episode (T steps).

    Attributes:
        task: task name. seed: its reset seed. policy: the policy's name.
        states: (T + 1, STATE_DIM) float64 privileged states, the first after reset.
        actions: (T, ACTION_DIM) float64. rewards: (T,) float64.
        success: whether it ended in success. truncated: whether the time limit ended it.
    """

    task: str
    seed: int
    policy: str
    states: np.ndarray = field(repr=False)
    actions: np.ndarray = field(repr=False)
    rewards: np.ndarray = field(repr=False)
    success: bool
    truncated: bool

    @property
    def length(self) -> int:
        return len(self.actions)

    def discounted_return(self, gamma: float = 1.0) -> float:
        return float(np.sum(self.rewards * gamma ** np.arange(len(self.rewards))))

    @property
    def max_pad_force(self) -> float:
        """N, the largest normal force on either pad over the episode."""
        return float(self.states[:, STATE["pad_force"]].max())

    @property
    def both_pads_while_rising(self) -> bool:
        """Whether both pads pressed on the object at every step it was more than ``RISE`` above
        its start (a lifted object held, not balanced or pushed); False if it never rose."""
        height = self.states[:, STATE["object_pos"]][:, 2]
        rising = height > height[0] + RISE
        both = np.all(self.states[:, STATE["pad_force"]] > CONTACT_FORCE, axis=1)
        return bool(rising.any() and both[rising].all())

    @property
    def both_pads_at_end(self) -> bool:
        """Whether both pads pressed on something at the last step."""
        return bool(np.all(self.states[-1, STATE["pad_force"]] > CONTACT_FORCE))

    def row(self, gamma: float = 0.99) -> dict:
        """The episode's line of ``episodes.csv``."""
        return {"seed": self.seed, "success": int(self.success), "length": self.length,
                "return": round(self.discounted_return(), 6),
                "discounted_return": round(self.discounted_return(gamma), 6),
                "max_pad_force_n": round(self.max_pad_force, 4),
                "both_pads_while_rising": int(self.both_pads_while_rising),
                "both_pads_at_end": int(self.both_pads_at_end)}


def make_env(task: str, obs_mode: str = "state", **kwargs):
    """The gymnasium environment of ``task`` (with its time limit)."""
    import gymnasium as gym

    import policy.envs  # noqa: F401  (registers the tasks)
    from policy.envs import env_id

    return gym.make(env_id(task), obs_mode=obs_mode, **kwargs)


def run_episode(env, policy, seed: int, task: str, policy_name: str, observe=None) -> Episode:
    """Reset ``env`` with ``seed`` and run ``policy`` until the episode ends; ``observe``, if
    given, is called with every observation (the first after reset included)."""
    if hasattr(policy, "reset"):
        policy.reset()
    observation, info = env.reset(seed=int(seed))
    if observe is not None:
        observe(observation)
    states, actions, rewards = [observation["state"].copy()], [], []
    terminated = truncated = False
    while not (terminated or truncated):
        action = np.asarray(policy(observation), dtype=np.float64)
        observation, reward, terminated, truncated, info = env.step(action)
        if observe is not None:
            observe(observation)
        states.append(observation["state"].copy())
        actions.append(action)
        rewards.append(float(reward))
    return Episode(task=task, seed=int(seed), policy=policy_name, states=np.array(states),
                   actions=np.array(actions), rewards=np.array(rewards), success=bool(info["is_success"]),
                   truncated=bool(truncated and not terminated))


class EpisodeWorker:
    """An environment and a policy, running episodes by seed (the body of a Ray actor)."""

    def __init__(self, task: str, spec: PolicySpec):
        import torch

        torch.set_num_threads(1)
        self.task, self.spec = task, spec
        obs_mode, env_kwargs = spec.environment()
        self.env = make_env(task, obs_mode, **env_kwargs)
        self.policy = spec.build(self.env.unwrapped)

    def run(self, seed: int) -> Episode:
        return run_episode(self.env, self.policy, seed, self.task, self.spec.name)


def collect(task: str, spec: PolicySpec, seeds, ray_address: str | None = None,
            progress: bool = True) -> list[Episode]:
    """Episodes of ``spec`` on ``task``, one per seed, in the order of ``seeds``, in the
    observation mode the policy reads (`PolicySpec.environment`).

    Args:
        ray_address: None runs here, in this process; ``"auto"``, ``"local"`` or a cluster
            address runs them on Ray actors (one per CPU Ray offers, at most one per seed).
        progress: show a progress bar over episodes.
    """
    from tactile.progress import progress_bar

    seeds = [int(s) for s in seeds]
    if ray_address is None:
        worker = EpisodeWorker(task, spec)
        return [worker.run(seed) for seed in progress_bar(seeds, desc=f"{task} episodes", unit="episode",
                                                        disable=not progress)]
    return _collect_on_ray(task, spec, seeds, ray_address, progress)


def _collect_on_ray(task, spec, seeds, address, progress) -> list[Episode]:
    import ray
    from ray.util import ActorPool

    from policy.ray_cluster import join_ray
    from tactile.progress import progress_bar

    join_ray(address)
    workers = max(1, min(len(seeds), int(ray.available_resources().get("CPU", 1))))
    remote = ray.remote(num_cpus=1)(EpisodeWorker)
    pool = ActorPool([remote.remote(task, spec) for _ in range(workers)])
    episodes = []
    bar = progress_bar(total=len(seeds), desc=f"{task} episodes (ray, {workers} actors)", unit="episode",
                       disable=not progress)
    for episode in pool.map(lambda actor, seed: actor.run.remote(seed), seeds):
        episodes.append(episode)
        bar.update(1)
    bar.close()
    return episodes

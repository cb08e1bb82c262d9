"""Seeded episodes of any policy: one episode, a local or Ray collector, an episode dataset on disk."""

from policy.rollout.episodes import Episode, PolicySpec, collect, run_episode
from policy.rollout.dataset import load_episodes, save_episodes

__all__ = ["Episode", "PolicySpec", "collect", "run_episode", "load_episodes", "save_episodes"]

"""Episode datasets on disk: one folder, written whole (`tactile.files.atomic_directory`).

Layout: ``episodes.npz`` (``states`` (sum T+1, STATE_DIM), ``actions`` (sum T, ACTION_DIM),
``rewards`` (sum T,), per-episode ``seeds``, ``lengths``, ``success``, ``truncated``) and
``meta.json`` (``format_version``, ``kind``, task, policy, episode count, the command).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from policy.rollout.episodes import Episode
from tactile.files import atomic_directory, write_json_atomic

FORMAT_VERSION = 1
KIND = "episode_dataset"


def save_episodes(directory, episodes: list[Episode], command: str = "") -> Path:
    """Write ``episodes`` (all of one task and policy) as a dataset folder; returns it."""
    if not episodes:
        raise ValueError("episodes: expected at least one episode")
    tasks, policies = {e.task for e in episodes}, {e.policy for e in episodes}
    if len(tasks) != 1 or len(policies) != 1:
        raise ValueError(f"episodes: expected one task and one policy, got {sorted(tasks)} and {sorted(policies)}")
    directory = Path(directory)
    with atomic_directory(directory) as staging:
        with open(staging / "episodes.npz", "wb") as stream:
            np.savez_compressed(
                stream, states=np.concatenate([e.states for e in episodes]),
                actions=np.concatenate([e.actions for e in episodes]),
                rewards=np.concatenate([e.rewards for e in episodes]),
                seeds=np.array([e.seed for e in episodes]), lengths=np.array([e.length for e in episodes]),
                success=np.array([e.success for e in episodes]), truncated=np.array([e.truncated for e in episodes]))
        write_json_atomic(staging / "meta.json", {"format_version": FORMAT_VERSION, "kind": KIND,
                                                  "task": tasks.pop(), "policy": policies.pop(),
                                                  "episodes": len(episodes), "command": command})
    return directory


def load_episodes(directory) -> list[Episode]:
    """Read a dataset written by `save_episodes`; ``ValueError`` naming what is missing or corrupt."""
    directory = Path(directory)
    try:
        meta = json.loads((directory / "meta.json").read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"{directory / 'meta.json'}: not a readable episode dataset ({error})") from error
    if meta.get("kind") != KIND or meta.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{directory}: not an episode dataset of format {FORMAT_VERSION}")
    try:
        with np.load(directory / "episodes.npz", allow_pickle=False) as archive:
            data = {key: archive[key] for key in archive.files}
    except (OSError, ValueError) as error:
        raise ValueError(f"{directory / 'episodes.npz'}: unreadable ({error})") from error
    lengths = data["lengths"]
    if lengths.sum() != len(data["actions"]) or (lengths + 1).sum() != len(data["states"]):
        raise ValueError(f"{directory / 'episodes.npz'}: lengths do not match the arrays")
    episodes, step, state = [], 0, 0
    for k, length in enumerate(lengths):
        episodes.append(Episode(task=meta["task"], seed=int(data["seeds"][k]), policy=meta["policy"],
                                states=data["states"][state:state + length + 1],
                                actions=data["actions"][step:step + length], rewards=data["rewards"][step:step + length],
                                success=bool(data["success"][k]), truncated=bool(data["truncated"][k])))
        step, state = step + length, state + length + 1
    return episodes

"""A replay buffer that draws a fixed share of every batch from demonstrations (as RLPD does).

stable-baselines3 builds it (``replay_buffer_class``) and pickles it with the run's checkpoint;
the demonstrations and the generator that samples them travel with it, so a resumed run
draws the same batches it would have drawn uninterrupted.
"""

from __future__ import annotations

import numpy as np
import torch
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples


class DemoMixReplayBuffer(ReplayBuffer):
    """SB3's replay buffer of online transitions plus a fixed set of demonstration transitions.

    Args (besides `ReplayBuffer`'s):
        demonstrations: `policy.learn.demonstrations.scripted_transitions` output.
        demo_fraction: share of each sampled batch taken from the demonstrations, in [0, 1).
        seed: seeds the generator choosing demonstration transitions.
    """

    def __init__(self, *args, demonstrations: dict, demo_fraction: float = 0.5, seed: int = 0, **kwargs):
        super().__init__(*args, **kwargs)
        if not 0.0 <= demo_fraction < 1.0:
            raise ValueError(f"demo_fraction: expected a share in [0, 1), got {demo_fraction!r}")
        if len(demonstrations["observations"]) == 0 and demo_fraction > 0:
            raise ValueError("demonstrations: empty, but demo_fraction > 0")
        self.demonstrations = {k: np.asarray(v, dtype=np.float32) for k, v in demonstrations.items()
                               if k != "successes"}
        self.demo_fraction = float(demo_fraction)
        self.demo_rng = np.random.default_rng(seed)

    def sample(self, batch_size: int, env=None) -> ReplayBufferSamples:
        n_demo = int(round(batch_size * self.demo_fraction))
        online = super().sample(batch_size - n_demo, env)
        if n_demo == 0:
            return online
        demo = self.demonstrations
        rows = self.demo_rng.integers(0, len(demo["observations"]), size=n_demo)
        done = demo["dones"][rows] * (1.0 - demo["timeouts"][rows])
        parts = (demo["observations"][rows], demo["actions"][rows], demo["next_observations"][rows],
                 done.reshape(-1, 1), demo["rewards"][rows].reshape(-1, 1))
        return ReplayBufferSamples(*(torch.cat([a, self.to_torch(b)]) for a, b in zip(online, parts)))

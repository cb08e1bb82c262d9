"""Episodes that start where another policy has taken them: a teacher that can recover.

DAgger asks the teacher to label the states the *student* visits. A SAC teacher trained only on
its own episodes is good from the reset states and poor off them: measured on Pick and Place,
the shipped teacher handed the episode after the shipped student's first 25, 60 or 120 steps
succeeds in 14, 8 and 8 of 20 (19 of 20 from the reset), so where the student errs its labels
are no better than the student. `PrefixStarts` lets a teacher train (and be evaluated) from
such states: at a reset it lets a *prefix policy* (a student, another teacher, the scripted
controller) act for a random number of steps, and the learner takes over from there, on the
same episode and its time limit.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

PREFIX_SALT = 7_321  # keeps the prefix draws apart from every other generator of a run


class PrefixStarts(gym.Wrapper):
    """At each reset, with probability ``share`` the prefix policy acts for ``k ~ U{1..steps}``
    steps before the episode is handed over. If the prefix ends the episode (it succeeded at step
    ``j``), the environment is reset again with the same ``seed`` and the prefix stops after
    ``j`` steps, which ends (lengths only shrink) and, for a deterministic prefix on an explicit
    seed, hands over one step short of that success.

    Args:
        env: a `policy.envs` task in the observation mode the prefix policy reads (full mode for
            a student; the learner reads the ``state`` entry either way).
        prefix: callable observation -> (ACTION_DIM,) action, with an optional ``reset()``.
        share: probability in [0, 1] that an episode starts with a prefix.
        steps: the longest prefix, >= 1 environment steps.
        seed: seeds the draws; episode ``e``'s draws depend on (seed, e) only, so a resumed run
            draws what the uninterrupted one would.
        episodes_started: resets already done (a resumed run's count).
    """

    def __init__(self, env, prefix, share: float, steps: int, seed: int = 0, episodes_started: int = 0):
        super().__init__(env)
        if not 0.0 <= share <= 1.0:
            raise ValueError(f"share: expected a probability in [0, 1], got {share!r}")
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
            raise ValueError(f"steps: expected a positive integer (the longest prefix), got {steps!r}")
        self.prefix, self.share, self.steps, self.seed = prefix, share, int(steps), seed
        self.episodes_started = episodes_started
        self.last_prefix = 0  # steps the last reset's prefix took (0: none)

    def reset(self, *, seed=None, options=None):
        rng = np.random.default_rng([PREFIX_SALT, self.seed, self.episodes_started])
        self.episodes_started += 1
        length = int(rng.integers(1, self.steps + 1)) if rng.random() < self.share else 0
        while True:
            observation, info = self.env.reset(seed=seed, options=options)
            if hasattr(self.prefix, "reset"):
                self.prefix.reset()
            ended_at = None
            for taken in range(length):
                observation, _, terminated, truncated, info = self.env.step(self.prefix(observation))
                if terminated or truncated:
                    ended_at = taken
                    break
            if ended_at is None:
                self.last_prefix = length
                return observation, info
            length = ended_at  # the prefix ended the episode (it succeeded): reset, stop short of that step

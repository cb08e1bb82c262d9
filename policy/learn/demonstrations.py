"""Scripted demonstrations as replay transitions for a teacher's buffer.

The scripted controllers solve every task; their episodes, half of them with Gaussian noise on
the executed actions (so the buffer also shows recoveries), give SAC the successes that
random exploration on CPU would take millions of steps to find.
"""

from __future__ import annotations

import numpy as np

from policy import seeds as seed_ranges


def scripted_transitions(task: str, episodes: int, noise: float, progress: bool = True) -> dict:
    """Transitions of ``episodes`` scripted episodes on the demonstration seeds.

    Even-numbered episodes run the controller as it is, odd ones add ``N(0, noise^2)`` to each
    action entry (clipped to [-1, 1]); the executed action is what is stored.

    Returns:
        dict of ``observations``, ``next_observations`` (N, STATE_DIM) float32, ``actions``
        (N, ACTION_DIM) float32, ``rewards`` (N,), ``dones`` (N,) (terminated),
        ``timeouts`` (N,) (cut by the time limit), ``successes`` (episodes,) bool.
    """
    from policy.policies import ScriptedPolicy
    from policy.rollout.episodes import make_env
    from tactile.progress import progress_bar

    env = make_env(task, "state")
    controller = ScriptedPolicy(env.unwrapped)
    out = {name: [] for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")}
    successes = []
    for k in progress_bar(range(episodes), desc=f"{task} demonstrations", unit="episode", disable=not progress):
        seed = seed_ranges.DEMONSTRATIONS + k
        rng = np.random.default_rng(seed)
        observation, info = env.reset(seed=seed)
        terminated = truncated = False
        while not (terminated or truncated):
            action = controller(observation)
            if k % 2 == 1:
                action = np.clip(action + rng.normal(0.0, noise, action.shape), -1.0, 1.0)
            next_observation, reward, terminated, truncated, info = env.step(action)
            out["observations"].append(observation["state"])
            out["next_observations"].append(next_observation["state"])
            out["actions"].append(action)
            out["rewards"].append(reward)
            out["dones"].append(terminated)
            out["timeouts"].append(truncated and not terminated)
            observation = next_observation
        successes.append(bool(info["is_success"]))
    env.close()
    arrays = {name: np.asarray(values, dtype=np.float32) for name, values in out.items()}
    arrays["successes"] = np.array(successes)
    return arrays

"""TARS manipulation world: environment steps per second on one core, and scripted success.

Targets (issue 5): at least 1,000 steps/s with privileged observations only
(``obs_mode="state"``) and at least 100 steps/s with the 8192-point cloud and both tactile
readings (``obs_mode="full"``). Steps are taken by each task's scripted controller (its cost
included, resets excluded), so the scene holds the contacts of a real episode.

Run: ``python bench/bench_envs.py`` (speed), ``python bench/bench_envs.py --scripted 50``
(also the scripted success rate over seeds 0..49 of every task).
"""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine_line  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

from policy.envs import TASKS, env_id, scripted_policy  # noqa: E402

TARGETS = {"state": 1000.0, "full": 100.0}  # steps/s


def steps_per_second(task: str, obs_mode: str, steps: int) -> float:
    """Median over episodes of scripted-controller steps per second (resets not timed)."""
    env = gym.make(env_id(task), obs_mode=obs_mode)
    policy = scripted_policy(env)
    rates, taken, seed = [], 0, 0
    while taken < steps:
        obs, _ = env.reset(seed=seed)
        start, count, done = time.perf_counter(), 0, False
        while not done:
            obs, _, terminated, truncated, _ = env.step(policy(obs))
            count += 1
            done = terminated or truncated
        rates.append(count / (time.perf_counter() - start))
        taken += count
        seed += 1
    return float(np.median(rates))


def scripted_success(task: str, episodes: int) -> tuple[int, float]:
    """(successes over seeds 0..episodes-1, mean episode length in steps)."""
    env = gym.make(env_id(task), obs_mode="state")
    policy = scripted_policy(env)
    wins, lengths = 0, []
    for seed in range(episodes):
        obs, info = env.reset(seed=seed)
        done, count = False, 0
        while not done:
            obs, _, terminated, truncated, info = env.step(policy(obs))
            count += 1
            done = terminated or truncated
        wins += info["is_success"]
        lengths.append(count)
    return wins, float(np.mean(lengths))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="timed steps per task and mode")
    parser.add_argument("--scripted", type=int, default=0, help="episodes per task for the success rate")
    args = parser.parse_args()
    print(machine_line())
    print(f"environment steps per second (scripted controller, median over episodes, >= {args.steps} steps)")
    for task in sorted(TASKS):
        cells = []
        for mode, target in TARGETS.items():
            rate = steps_per_second(task, mode, args.steps)
            cells.append(f"{mode}: {rate:7.0f}/s ({'met' if rate >= target else 'MISSED'} >= {target:g})")
        print(f"  {task:<11}" + "   ".join(cells))
    if args.scripted:
        print(f"scripted controller success over seeds 0..{args.scripted - 1}")
        for task in sorted(TASKS):
            wins, length = scripted_success(task, args.scripted)
            print(f"  {task:<11}{wins}/{args.scripted} = {100 * wins / args.scripted:.0f}%   "
                  f"mean episode {length:.1f} steps")


if __name__ == "__main__":
    main()

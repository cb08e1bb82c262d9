"""``tars demo``: the main job on shipped data, no arguments needed.

1-4. The sensing half (`calibration.demo`): the membrane model, the simulated and real soft
     bubble, the GelSight Mini.
5.   The shipped SAC teachers (``data/policies/<task>/teacher``): 10 episodes of each task
     on evaluation seeds 0-9 in state mode, success rates printed, and one Lift episode of
     its teacher written as a PNG strip.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

STRIP_FRAMES = 8
DEMO_EPISODES = 10


def add_demo_arguments(parser: argparse.ArgumentParser) -> None:
    from calibration.demo import add_demo_arguments as add_sensing_arguments

    add_sensing_arguments(parser)


def run_policies(out: Path, data: Path) -> dict:
    """Each shipped teacher on 10 seeded episodes; a PNG strip of the Lift teacher's first."""
    from policy.envs import TASKS
    from policy.rollout import PolicySpec, collect

    shipped = {task: data / "policies" / task / "teacher" for task in sorted(TASKS)}
    shipped = {task: path for task, path in shipped.items() if (path / "teacher.zip").is_file()}
    print(f"5. SAC teachers on the privileged state: {DEMO_EPISODES} episodes each (seeds 0-{DEMO_EPISODES - 1})")
    if not shipped:
        print("   none shipped (train one with `tars train teacher --task Lift`)")
        return {}
    rates = {}
    for task, path in shipped.items():
        episodes = collect(task, PolicySpec(str(path)), range(DEMO_EPISODES), progress=False)
        successes = sum(e.success for e in episodes)
        rates[task] = successes / len(episodes)
        print(f"   {task:10s} {successes:2d}/{len(episodes)} successes, mean length "
              f"{sum(e.length for e in episodes) / len(episodes):.0f} steps")
    missing = sorted(set(TASKS) - set(shipped))
    if missing:
        print(f"   not shipped yet: {', '.join(missing)}")
    if "Lift" in shipped:
        picture = lift_strip(shipped["Lift"], out / "lift_teacher.png")
        print(f"   a Lift episode of its teacher: {picture}")
    return rates


def lift_strip(teacher: Path, path: Path, seed: int = 0) -> Path:
    """A PNG strip of ``STRIP_FRAMES`` frames of one Lift episode of ``teacher``."""
    import numpy as np

    from policy.envs.render import frame_strip, render_scene
    from policy.policies import TeacherPolicy
    from policy.rollout.episodes import make_env
    from tactile.files import write_png_atomic

    env = make_env("Lift", "state")
    policy = TeacherPolicy(teacher)
    observation, info = env.reset(seed=seed)
    task = env.unwrapped
    frames = [render_scene(task.model, task.data)]
    done = False
    while not done:
        observation, _, terminated, truncated, info = env.step(policy(observation))
        frames.append(render_scene(task.model, task.data))
        done = terminated or truncated
    chosen = np.unique(np.linspace(0, len(frames) - 1, STRIP_FRAMES).round().astype(int))
    outcome = "lifted" if info["is_success"] else "not lifted"
    labels = [f"step {i}" + (f" ({outcome})" if i == chosen[-1] else "") for i in chosen]
    return write_png_atomic(path, frame_strip([frames[i] for i in chosen], labels))


def run_demo(args: argparse.Namespace) -> int:
    from calibration.demo import run_sensing

    start = time.perf_counter()
    run_sensing(args)
    run_policies(Path(args.out), Path(args.data))
    print(f"done in {time.perf_counter() - start:.0f} s; outputs in {args.out}")
    return 0

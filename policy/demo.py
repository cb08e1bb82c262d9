"""``tars demo``: the main job on shipped data, no arguments needed.

1-4. The sensing half (`calibration.demo`): the membrane model, the simulated and real soft
     bubble, the GelSight Mini.
5.   The shipped SAC teachers (``data/policies/<task>/teacher``): 10 episodes of each task
     on evaluation seeds 0-9 in state mode, success rates printed, and one Lift episode of
     its teacher written as a PNG strip.
6.   The shipped Lift student (``data/policies/Lift/student``): a few episodes in full mode
     from the cloud and touch alone, and one PNG of the cloud at the first step both pads
     touch, coloured by affordance (the student's VTA, else the shipped hindsight VTA), the
     tactile points marked.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

STRIP_FRAMES = 8
DEMO_EPISODES = 10
STUDENT_EPISODES = 5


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


def run_student(out: Path, folder: Path, vta_folder: Path | None = None) -> float | None:
    """The Lift student in ``folder`` on ``STUDENT_EPISODES`` seeded episodes; a PNG of its
    cloud at the first step with both pads in contact, coloured by the student's VTA or, for
    a student without one, by the VTA in ``vta_folder``. Returns the success rate (None
    when there is no student)."""
    from policy.rollout.episodes import make_env, run_episode
    from policy.student.affordance import AffordanceModel
    from policy.student.plots import plot_cloud_affordance
    from policy.student.student import StudentPolicy, is_student_folder, student_environment

    print(f"6. The Lift student (cloud, touch and proprioception only): {STUDENT_EPISODES} episodes "
          f"(seeds 0-{STUDENT_EPISODES - 1})")
    if not is_student_folder(folder):
        print("   none shipped (train one with `tars train student --task Lift`)")
        return None
    student = StudentPolicy(folder)
    mode, kwargs = student_environment(folder)
    env = make_env("Lift", mode, **kwargs)
    grasp = {}

    def watch(observation):
        if "observation" not in grasp and observation["tactile_mask"].any(axis=1).all():
            grasp["observation"] = observation

    successes = 0
    for seed in range(STUDENT_EPISODES):
        episode = run_episode(env, student, seed, "Lift", str(folder), observe=watch if seed == 0 else None)
        successes += episode.success
        print(f"   seed {seed}: {'lifted' if episode.success else 'not lifted'} after {episode.length} steps")
    vta = student.vta
    if vta is None and vta_folder is not None and (vta_folder / "vta.pt").is_file():
        vta = AffordanceModel.load(vta_folder)
    if grasp and vta is not None:
        source = "its VTA" if student.vta is not None else f"the shipped {vta.label} VTA, the student uses none"
        picture = plot_cloud_affordance(out / "lift_student_affordance.png", grasp["observation"],
                                        vta.predict(grasp["observation"]),
                                        f"Lift student, seed 0, first step with both pads touching: {source}")
        print(f"   its cloud at the grasp coloured by affordance ({source}): {picture}")
    return successes / STUDENT_EPISODES


def run_demo(args: argparse.Namespace) -> int:
    from calibration.demo import run_sensing

    start = time.perf_counter()
    run_sensing(args)
    run_policies(Path(args.out), Path(args.data))
    lift = Path(args.data) / "policies" / "Lift"
    run_student(Path(args.out), lift / "student", lift / "vta-hindsight")
    print(f"done in {time.perf_counter() - start:.0f} s; outputs in {args.out}")
    return 0

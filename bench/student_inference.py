"""Student inference cost per step, on one CPU thread: VTA (PointNet++) + VTP (PointNet + mixture).

Runs a scripted Lift episode in full mode with the student's cloud, keeps its observations and
times, per observation, the inputs (`student_inputs`), the VTA's affordance and the VTP's action
(most likely component), for the CPU configuration (640 points) and the paper's (8192). The
networks are freshly initialised at the shipped sizes (time does not depend on the weights);
``--student DIR`` times a trained folder instead. Prints medians and the machine's threads.

    .venv/bin/python bench/student_inference.py [--repeats 3] [--student data/policies/Lift/student]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import torch


def observations(points: int, seed: int = 0) -> list[dict]:
    from policy.policies import ScriptedPolicy
    from policy.rollout.episodes import make_env, run_episode
    from policy.student.inputs import student_cloud

    env = make_env("Lift", "full", cloud=student_cloud(points))
    kept = []
    run_episode(env, ScriptedPolicy(env.unwrapped), seed, "Lift", "scripted", observe=kept.append)
    return kept


def time_policy(policy, frames: list[dict], repeats: int) -> dict:
    """Median ms per observation of inputs, VTA and VTP."""
    from policy.student.inputs import student_inputs

    parts = {"inputs": [], "vta": [], "vtp": [], "total": []}
    for _ in range(repeats):
        for observation in frames:
            start = time.perf_counter()
            affordance = None if policy.vta is None else policy.vta.predict(observation)
            after_vta = time.perf_counter()
            inputs = student_inputs(observation, affordance)
            after_inputs = time.perf_counter()
            policy.act(inputs)
            end = time.perf_counter()
            parts["vta"].append(after_vta - start)
            parts["inputs"].append(after_inputs - after_vta)
            parts["vtp"].append(end - after_inputs)
            parts["total"].append(end - start)
    return {name: 1e3 * float(np.median(values)) for name, values in parts.items()}


def fresh_student(points: int):
    from policy.learn.dagger import StudentConfig
    from policy.networks.vtp import VTPNetwork
    from policy.student.affordance import AffordanceModel
    from policy.student.student import StudentNetworkPolicy

    torch.manual_seed(0)
    network = VTPNetwork(StudentConfig(points=points).network_config())
    return StudentNetworkPolicy(network, AffordanceModel("hindsight"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="passes over the episode's observations")
    parser.add_argument("--student", default=None, help="a trained student folder to time (its own cloud)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"machine: {platform.machine()}, {os.cpu_count()} logical CPUs; torch threads: {torch.get_num_threads()}")
    print("| configuration | observations | inputs ms | VTA ms | VTP ms | total ms (median per step) |")
    print("|---|---|---|---|---|---|")
    if args.student:
        from policy.student.student import StudentPolicy

        policy = StudentPolicy(args.student)
        cases = [(f"{args.student} ({policy.info['points']} points)", policy, int(policy.info["points"]))]
    else:
        cases = [(f"{points} points, VTA + VTP", fresh_student(points), points) for points in (640, 8192)]
    for label, policy, points in cases:
        frames = observations(points)
        if policy.vta is not None:
            policy.vta.predict(frames[0])  # warm-up
        result = time_policy(policy, frames, args.repeats)
        print(f"| {label} | {len(frames)} x {args.repeats} | {result['inputs']:.2f} | {result['vta']:.2f} | "
              f"{result['vtp']:.2f} | {result['total']:.2f} |")


if __name__ == "__main__":
    main()

"""How many of the student's camera rows fall on the grasped thing, at full density and in the DS test?

Run: ``.venv/bin/python bench/cloud_object_share.py [--tasks Lift PickPlace PullDrawer OpenDoor]
[--episodes 10]`` (about a minute per task on one core).

The shipped teacher runs ``--episodes`` episodes per task (seeds 1000 onwards, clear of the
evaluation seeds) in full observation mode with the student's cloud
(`policy.student.inputs.student_cloud`: the camera's points above the table, 512 camera rows at
the CPU configuration). At every step the camera's cropped points are split by the body they hit;
the share on the grasped body (the object, or the drawer or door carrying the handle), times the
camera rows of the full cloud and of the 4x downsampled one, is how many rows a uniform draw puts
on it. Printed per task: the median and 10th percentile over all steps, and the share of steps
with fewer than 2 rows on it in the DS cloud (Poisson, from the expected count). The DS test
keeps the camera and draws 4x fewer rows, so a small object keeps a quarter of its few points.
"""

import argparse

import common  # noqa: F401  (first: single-threaded BLAS before numpy loads)
import numpy as np

from policy.envs import TASKS
from policy.policies import TeacherPolicy
from policy.rollout.episodes import make_env
from policy.student.inputs import CPU_POINTS, DS_FACTOR, student_cloud
from tactile.commands import shipped_data_dir

FIRST_SEED = 1000  # clear of seeds 0-299, which `tars evaluate policy --seed` runs for the README


def grasped_shares(task: str, episodes: int) -> np.ndarray:
    """(S,) share of the camera's cropped points on the grasped body, one per step of the
    teacher's ``episodes`` episodes."""
    env = make_env(task, "full", cloud=student_cloud(CPU_POINTS))
    world = env.unwrapped
    teacher = TeacherPolicy(shipped_data_dir() / "policies" / task / "teacher")
    shares = []
    for episode in range(episodes):
        observation, _ = env.reset(seed=FIRST_SEED + episode)
        done = False
        while not done:
            _, geoms = world.camera.points(world.data)  # a second cast of the step's camera, for its geoms
            shares.append(np.mean(world.model.geom_bodyid[geoms] == world.grasped_body()) if len(geoms) else 0.0)
            observation, _, terminated, truncated, _ = env.step(teacher(observation))
            done = terminated or truncated
    env.close()
    return np.asarray(shares)


def fewer_than_two(expected: np.ndarray) -> np.ndarray:
    """P(N < 2) for N ~ Poisson(expected), elementwise."""
    return np.exp(-expected) * (1.0 + expected)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", choices=sorted(TASKS), default=["Lift", "PickPlace", "PullDrawer", "OpenDoor"])
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    full, sparse = student_cloud(CPU_POINTS), student_cloud(CPU_POINTS, DS_FACTOR)
    rows_full = full.num_points - full.num_tactile
    rows_sparse = sparse.num_points - sparse.num_tactile
    print(common.machine_line())
    print(f"camera rows: {rows_full} (full), {rows_sparse} (DS {DS_FACTOR}x); teacher episodes from seed {FIRST_SEED}")
    print("| task | steps | grasped body's share of the camera points, median (10th pct) "
          "| rows on it, full | rows on it, DS | steps with under 2 DS rows on it |")
    print("|---|---|---|---|---|---|")
    for task in args.tasks:
        shares = grasped_shares(task, args.episodes)
        expected_sparse = shares * rows_sparse
        print(f"| {task} | {len(shares)} | {100 * np.median(shares):.1f}% ({100 * np.percentile(shares, 10):.1f}%) "
              f"| {np.median(shares) * rows_full:.1f} ({np.percentile(shares, 10) * rows_full:.1f}) "
              f"| {np.median(expected_sparse):.1f} ({np.percentile(expected_sparse, 10):.1f}) "
              f"| {100 * np.mean(fewer_than_two(expected_sparse)):.0f}% |", flush=True)


if __name__ == "__main__":
    main()

"""Where the GelSight path's touch differs from the geometric (oracle) touch the students learnt on.

Runs a shipped student (``data/policies/TASK/student``) with ``tactile_source="gelsight"`` and, at
every step where a pad touches something, also reads that pad the geometric way (the ray-cast
height map above the contact threshold, MuJoCo's wrench). Per task it prints:

- the normal force each source gives (the student reads both pads' normal forces in its
  proprioception): medians and the mean absolute error of the GelSight (CNN) value;
- how steep the pad's force is in its indentation, MuJoCo's newtons per millimetre of the
  deepest indentation: a gel whose force follows what the camera sees would give one law on
  every task; the environments' box gel (``GelSightPadConfig.gel_model="box"``, force from
  MuJoCo's contact points, not from the indented area) gives one per object;
- the contact points: how many each source gives and how far their centroids lie apart;
- what the rendered images show: the share of the pad pressed and its deepest point (the gel
  law's indentation), to set beside the CNN's training presses (their contact covers a median 5%
  of the pad and at most 20%, `tars simulate gelsight` prints each set's);
- the student's successes over the episodes, and with ``--oracle-wrench`` also its successes
  when it reads the GelSight contact points but MuJoCo's wrench (which half of the path costs).

Run: ``python bench/gelsight_reading_agreement.py [--tasks Lift PullDrawer ...] [--episodes 3]
[--oracle-wrench] [--indentation force|penetration]`` (seeds from 0; each touching step renders and reads an image, about 80 ms).
"""

import argparse

import common  # noqa: F401  (first: single-threaded BLAS before numpy loads)
import numpy as np
import torch

from policy.envs import TASKS
from policy.rollout.episodes import make_env, run_episode
from policy.student.student import StudentPolicy, student_environment
from tactile.reading import TactileReading
from tactile.sim.gelsight_sensing import INDENTATIONS


def record(task: str, episodes: int, oracle_wrench: bool = False, indentation: str = "force",
           gelsight_model: str | None = None) -> tuple[np.ndarray, int]:
    """(K, 8) rows per touching pad reading over ``episodes`` student episodes (seeds from 0):
    oracle and GelSight normal force (N), oracle and GelSight point count, centroid distance
    (m, NaN when either has no points), deepest indentation (m), and of the indentation the
    image shows its share of the pad above the contact threshold and its deepest point (m);
    and the successes. With
    ``oracle_wrench`` the student is given the GelSight points with MuJoCo's wrench. ``indentation``:
    what the rendered images show (`tactile.sim.gelsight_sensing`); ``gelsight_model``: a wrench
    CNN folder to read the pads with instead of ``data/gelsight``."""
    path = f"data/policies/{task}/student"
    obs_mode, kwargs = student_environment(path, 1, "gelsight", gelsight_model)
    env = make_env(task, obs_mode, **kwargs)
    world, rows = env.unwrapped, []
    world._gelsight.indentation = indentation
    sensed_reading = type(world)._read_pad

    def read_both(self, index, rng):
        sensed = sensed_reading(self, index, rng)
        pad = self.pads[index]
        if np.any(self._contact_bodies() == self._pad_bodies[index]):
            oracle = pad.read(self.data, np.random.default_rng(index))
            both = len(oracle.points) and len(sensed.points)
            offset = np.linalg.norm(oracle.points[:, :2].mean(0) - sensed.points[:, :2].mean(0)) if both else np.nan
            shown = self._gelsight.height_map(index, self.data)
            rows.append((-oracle.wrench[2], -sensed.wrench[2], len(oracle.points), len(sensed.points), offset,
                         pad.height_map(self.data).max(), (shown > pad.config.contact_threshold).mean(),
                         shown.max()))
            if oracle_wrench:
                return TactileReading(sensed.sensor, sensed.points, oracle.wrench, None, sensed.pose, sensed.timestamp)
        return sensed

    world._read_pad = read_both.__get__(world)
    policy = StudentPolicy(path)
    successes = sum(run_episode(env, policy, seed, task, "student").success for seed in range(episodes))
    return np.asarray(rows, dtype=float).reshape(-1, 8), successes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--oracle-wrench", action="store_true",
                        help="also run the episodes with GelSight points and MuJoCo's wrench")
    parser.add_argument("--indentation", choices=INDENTATIONS, default="force",
                        help="what the pads' images show: the gel law's indentation under MuJoCo's force "
                             "(default) or MuJoCo's penetration of the box gel")
    parser.add_argument("--gelsight-model", default=None, metavar="DIR",
                        help="read the pads with the wrench CNN and adjustment in DIR (`tars train gelsight "
                             "--out`) instead of data/gelsight")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print("| task | touching readings | normal force, oracle / GelSight median (N) | GelSight error, mean abs (N) "
          "| oracle N per mm of depth, median | points, oracle / GelSight median | centroid offset median (mm) "
          "| image: pad share pressed / deepest (mm), medians | successes, GelSight "
          "| successes, GelSight points and MuJoCo's wrench |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for task in args.tasks:
        rows, successes = record(task, args.episodes, indentation=args.indentation, gelsight_model=args.gelsight_model)
        mixed = (f"{record(task, args.episodes, True, args.indentation, args.gelsight_model)[1]}/{args.episodes}"
                 if args.oracle_wrench else "")
        rows = rows[rows[:, 2] > 0]  # the oracle sees contact
        if not len(rows):
            print(f"| {task} | 0 | | | | | | | {successes}/{args.episodes} | {mixed} |")
            continue
        oracle, sensed, depth = rows[:, 0], rows[:, 1], rows[:, 5]
        steep = np.median(oracle[depth > 1e-4] / (1e3 * depth[depth > 1e-4]))
        print(f"| {task} | {len(rows)} | {np.median(oracle):.1f} / {np.median(sensed):.1f} "
              f"| {np.mean(np.abs(sensed - oracle)):.1f} | {steep:.1f} "
              f"| {np.median(rows[:, 2]):.0f} / {np.median(rows[:, 3]):.0f} | {1e3 * np.nanmedian(rows[:, 4]):.2f} "
              f"| {100 * np.median(rows[:, 6]):.0f}% / {1e3 * np.median(rows[:, 7]):.2f} "
              f"| {successes}/{args.episodes} | {mixed} |")


if __name__ == "__main__":
    main()

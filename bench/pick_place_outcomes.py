"""Where a Pick and Place policy's episodes end: how each failure happened.

Run: ``.venv/bin/python bench/pick_place_outcomes.py [--policy data/policies/PickPlace/student]
[--episodes 20] [--seed 0] [--downsample 4]`` (a student episode takes 2-4 s on one core).

The policy (a student folder, a teacher or ``scripted``) acts deterministically on evaluation
seeds ``seed, seed + 1, ...``; a student reads ``downsample`` times fewer points with
``--downsample`` (the DS test). Each episode is sorted by its privileged states, in this order:

- ``success``: the task's own criterion;
- ``never lifted``: the object never rose ``LIFTED`` above its start (the grasp missed);
- ``placed off the goal``: it ends at the goal table's height, let go, beyond ``PLACE_TOLERANCE``;
- ``held over the goal``: it ends at the goal table's height, still between both pads;
- ``reached the goal, then fell``: it came within ``PLACE_TOLERANCE`` of the goal and ends back
  on the main table;
- ``dropped on the way``: lifted, never within the tolerance, ends on the main table;
- ``held in the air``: anything else (lifted and still carried when time ran out).

Prints one line per episode (the closest approach to the goal and the final x-y distance) and
the count per outcome.
"""

import argparse
import sys
from collections import Counter
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

LIFTED = 0.03  # m above its start at which the object counts as lifted
LEVEL = 0.02  # m, an object within this of a surface's resting height rests there


def outcome(episode, tolerance: float) -> str:
    """The episode's outcome (see the module docstring)."""
    from policy.envs.base import STATE

    objects, goals = episode.states[:, STATE["object_pos"]], episode.states[:, STATE["goal"]]
    start, end, goal = objects[0], objects[-1], goals[-1]
    if episode.success:
        return "success"
    if objects[:, 2].max() < start[2] + LIFTED:
        return "never lifted"
    if abs(end[2] - goal[2]) < LEVEL:
        return "held over the goal" if episode.both_pads_at_end else "placed off the goal"
    if end[2] < start[2] + LEVEL:
        reached = np.linalg.norm(objects - goals, axis=1).min() < tolerance
        return "reached the goal, then fell" if reached else "dropped on the way"
    return "held in the air"


def main() -> None:
    import torch

    from policy.envs.base import STATE
    from policy.envs.tasks import PLACE_TOLERANCE
    from policy.policies import load_policy
    from policy.rollout.episodes import make_env, run_episode
    from policy.student.student import is_student_folder, student_environment

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", default=str(ROOT / "data" / "policies" / "PickPlace" / "student"),
                        help="a student folder, a teacher folder or 'scripted'")
    parser.add_argument("--episodes", type=int, default=20, help="episodes, on evaluation seeds seed, seed + 1, ...")
    parser.add_argument("--seed", type=int, default=0, help="the first evaluation seed")
    parser.add_argument("--downsample", type=int, default=1,
                        help="a student reads this many times fewer cloud points (the DS test)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if is_student_folder(args.policy):
        mode, options = student_environment(args.policy, args.downsample)
    elif args.downsample != 1:
        raise SystemExit(f"--downsample: only a student reads a cloud; {args.policy!r} is not a student folder")
    else:
        mode, options = "state", {}
    env = make_env("PickPlace", mode, **options)
    policy = load_policy(args.policy, env.unwrapped)
    counts = Counter()
    for seed in range(args.seed, args.seed + args.episodes):
        episode = run_episode(env, policy, seed, "PickPlace", args.policy)
        objects, goals = episode.states[:, STATE["object_pos"]], episode.states[:, STATE["goal"]]
        closest = np.linalg.norm(objects - goals, axis=1).min()
        final = np.linalg.norm(objects[-1, :2] - goals[-1, :2])
        ending = outcome(episode, PLACE_TOLERANCE)
        counts[ending] += 1
        print(f"seed {seed}: {ending:<28} {episode.length:>3} steps, closest "
              f"{100 * closest:5.1f} cm, final x-y {100 * final:5.1f} cm", flush=True)
    env.close()
    print(common.machine_line())
    sparse = f", {args.downsample}x fewer points" if args.downsample != 1 else ""
    print(f"PickPlace, {args.policy}{sparse}, seeds {args.seed}-{args.seed + args.episodes - 1}:")
    for name, count in counts.most_common():
        print(f"  {name:<28} {count:>3} / {args.episodes}")


if __name__ == "__main__":
    main()

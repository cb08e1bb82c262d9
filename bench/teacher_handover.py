"""How well a teacher recovers from where a student takes it: the hand-over test behind DAgger.

Run: ``.venv/bin/python bench/teacher_handover.py [--task PickPlace] [--teacher
data/policies/PickPlace/teacher] [--student data/policies/PickPlace/student] [--after 0 25 60 120]
[--episodes 20] [--seed 0]`` (about a minute per column on one core).

DAgger trusts the teacher's label in every state the student visits. Each column runs the
student (deterministically) for its first ``after`` steps of an evaluation episode and hands the
rest of the episode to the teacher: a teacher that could recover from anywhere would score
about its own success rate in every column (``after 0`` is the teacher alone). The student
alone is the last line. Episodes that end during the student's part count as the student's.
"""

import argparse
import sys
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


class HandOver:
    """The student for the first ``after`` steps of an episode, the teacher after (``after``
    None: the student throughout); a policy for `policy.rollout.episodes.run_episode`."""

    def __init__(self, student, teacher, after: int | None):
        self.student, self.teacher, self.after, self.step = student, teacher, after, 0

    def reset(self) -> None:
        self.step = 0
        for policy in (self.student, self.teacher):
            if hasattr(policy, "reset"):
                policy.reset()

    def __call__(self, observation: dict) -> np.ndarray:
        acting = self.student if self.after is None or self.step < self.after else self.teacher
        self.step += 1
        return acting(observation)


def main() -> None:
    import torch

    from policy.policies import load_policy
    from policy.rollout.episodes import make_env, run_episode
    from policy.student.student import student_environment

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="PickPlace")
    parser.add_argument("--teacher", default=None, help="teacher folder (default: data/policies/TASK/teacher)")
    parser.add_argument("--student", default=None, help="student folder (default: data/policies/TASK/student)")
    parser.add_argument("--after", type=int, nargs="+", default=[0, 25, 60, 120],
                        help="student steps before the hand-over, one column each")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per column, seeds seed, seed + 1, ...")
    parser.add_argument("--seed", type=int, default=0, help="the first evaluation seed")
    args = parser.parse_args()
    teacher_path = args.teacher or str(ROOT / "data" / "policies" / args.task / "teacher")
    student_path = args.student or str(ROOT / "data" / "policies" / args.task / "student")
    torch.set_num_threads(1)
    mode, options = student_environment(student_path)
    env = make_env(args.task, mode, **options)
    student, teacher = load_policy(student_path, env.unwrapped), load_policy(teacher_path, env.unwrapped)
    seeds = range(args.seed, args.seed + args.episodes)
    print(common.machine_line())
    print(f"{args.task}: teacher {teacher_path}, student {student_path}, seeds {seeds[0]}-{seeds[-1]}")
    for after in list(args.after) + [None]:
        policy = HandOver(student, teacher, after)
        wins = sum(run_episode(env, policy, seed, args.task, "hand-over").success for seed in seeds)
        label = "the student alone" if after is None else f"teacher after {after} student steps"
        print(f"  {label:<36} {wins:>3} / {args.episodes}", flush=True)
    env.close()


if __name__ == "__main__":
    main()

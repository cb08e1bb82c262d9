"""``tars train teacher``, ``tars evaluate policy`` and ``tars evaluate gap`` (argparse handlers).

Hyper-parameters are `policy.learn.teacher.TeacherConfig`'s fields (`tactile.commands`), so a
default is written once, in the dataclass.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tactile.commands import add_config_arguments, command_line, config_from_arguments, default_output_dir


def _task_choices():
    from policy.envs import TASKS

    return sorted(TASKS)


def add_train_teacher_arguments(parser: argparse.ArgumentParser) -> None:
    """``tars train teacher --task T [--steps N] [--seed S] [--out DIR] [--resume] ...``."""
    from policy.learn.teacher import TeacherConfig

    parser.add_argument("--task", choices=_task_choices(), required=True, help="which TARS task")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: out/teachers/TASK)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    parser.add_argument("--init", default=None, help="teacher folder whose networks, entropy coefficient and "
                        "optimisers start the run (same features and networks; the replay starts empty)")
    parser.add_argument("--starts-from", default=None, metavar="POLICY",
                        help="a student folder, teacher or 'scripted' that acts first in a share (--starts-share) "
                             "of the training episodes, 1..--starts-steps steps, so the teacher learns to recover "
                             "from where that policy takes it (policy.learn.starts)")
    add_config_arguments(parser.add_argument_group("training (TeacherConfig)"), TeacherConfig)


def run_train_teacher(args: argparse.Namespace) -> int:
    """Train or resume a teacher; print where the best policy is and what it reached."""
    from policy.learn.teacher import TeacherConfig, train_teacher

    config = config_from_arguments(TeacherConfig, args)
    out = args.out or Path("out/teachers") / args.task
    state = train_teacher(args.task, config, out, resume=args.resume, command=command_line(), init=args.init,
                          starts_from=args.starts_from)
    best = state["best"]
    print(f"{args.task} teacher: {state['steps']} environment steps, {state['wall_s'] / 60:.1f} min of training; "
          f"best evaluation {100 * best['eval_success']:.0f}% success ({config.eval_episodes} episodes) at "
          f"{best['steps']} steps, {best['wall_s'] / 60:.1f} min")
    print(f"wrote {out / 'teacher.zip'}, {out / 'training.csv'}, {out / 'learning_curve.png'}")
    return 0


def add_evaluate_policy_arguments(parser: argparse.ArgumentParser) -> None:
    """``tars evaluate policy --task T --policy PATH|scripted --episodes N --seed S [--out DIR]``."""
    parser.add_argument("--task", choices=_task_choices(), required=True, help="which TARS task")
    parser.add_argument("--policy", required=True,
                        help="'scripted' (the task's scripted controller), a teacher folder or zip, or a student folder")
    parser.add_argument("--episodes", type=int, default=100, help="episodes to run (default: 100)")
    parser.add_argument("--seed", type=int, default=0,
                        help="first episode seed; episodes use seed, seed+1, ... (evaluation seeds lie below "
                             "10,000,000: training uses the blocks above, see policy.seeds)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: out/evaluations/TASK)")
    parser.add_argument("--sample", action="store_true",
                        help="sample actions (a teacher's Gaussian, a student's mixture) instead of acting "
                             "deterministically (a student: its most likely component's mean)")
    parser.add_argument("--downsample", type=int, default=1, metavar="K",
                        help="a student reads K times fewer cloud points and tactile slots, same weights "
                             "(the DS test: 4); default 1")
    parser.add_argument("--tactile-source", choices=("oracle", "gelsight"), default="oracle",
                        help="a student's pads: 'oracle' (contact points from the simulated geometry, the default) "
                             "or 'gelsight' (rendered images, the contact detector and the wrench CNN)")
    parser.add_argument("--gelsight-model", default=None, metavar="DIR",
                        help="with --tactile-source gelsight: read the pads with the wrench CNN and adjustment "
                             "in DIR (a `tars train gelsight --out` folder) instead of data/gelsight")
    parser.add_argument("--object", default=None, metavar="NAME",
                        help="Lift and PickPlace: this object of policy.envs.objects instead of the training "
                             "object (the light bulb); the generalisation test of Table II")
    parser.add_argument("--ray", default=None, metavar="ADDRESS",
                        help="run the episodes on Ray: 'auto' (a running cluster), 'local' (start one here) "
                             "or a cluster address")


def run_evaluate_policy(args: argparse.Namespace) -> int:
    """Evaluate a policy; print the table, write the files."""
    from policy.evaluation import evaluate, markdown_table, write_evaluation
    from policy.rollout.episodes import PolicySpec

    name = args.policy if args.policy == "scripted" else str(Path(args.policy))
    spec = PolicySpec(name, deterministic=not args.sample, downsample=args.downsample,
                      tactile_source=args.tactile_source, object_name=args.object,
                      gelsight_model=args.gelsight_model)
    summary, episodes = evaluate(args.task, spec, args.episodes, args.seed, ray_address=args.ray)
    out = args.out or default_output_dir("evaluations", args.task)
    written = write_evaluation(out, summary, episodes, command=command_line())
    print(markdown_table(summary), end="")
    for path in written:
        print(f"wrote {path}")
    return 0


def add_evaluate_gap_arguments(parser: argparse.ArgumentParser) -> None:
    """``tars evaluate gap --first DIR [DIR ...] --second DIR [DIR ...]``."""
    parser.add_argument("--first", type=Path, nargs="+", required=True, metavar="DIR",
                        help="evaluation folders (`tars evaluate policy --out`), e.g. the full cloud's")
    parser.add_argument("--second", type=Path, nargs="+", required=True, metavar="DIR",
                        help="as many folders, the i-th run on the same seeds as the i-th --first, e.g. with "
                             "--downsample 4")


def run_evaluate_gap(args: argparse.Namespace) -> int:
    """Print the paired success gap of each pair of evaluations and of their pool."""
    from policy.evaluation_gap import gap_table, read_outcomes

    if len(args.first) != len(args.second):
        raise ValueError(f"--first and --second: expected as many folders in each, got {len(args.first)} and "
                         f"{len(args.second)}")
    pairs = [(read_outcomes(first), read_outcomes(second)) for first, second in zip(args.first, args.second)]
    print(gap_table(pairs), end="")
    return 0

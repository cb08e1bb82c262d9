"""``tars train vta``, ``tars train student``, ``tars train consistency`` and ``tars train average``
(argparse handlers).

Hyper-parameters are the fields of `policy.learn.vta.VTAConfig` and
`policy.learn.dagger.StudentConfig` and `policy.learn.consistency.ConsistencyConfig`
(`tactile.commands`), so a default is written once.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tactile.commands import add_config_arguments, command_line, config_from_arguments, shipped_data_dir


def _add_common(parser: argparse.ArgumentParser, kind: str) -> None:
    from policy.envs import TASKS

    parser.add_argument("--task", choices=sorted(TASKS), required=True, help="which TARS task")
    parser.add_argument("--teacher", default=None,
                        help="teacher folder, or 'scripted' (default: the shipped data/policies/TASK/teacher)")
    parser.add_argument("--out", type=Path, default=None, help=f"output folder (default: out/{kind}/TASK)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")


def _teacher(args) -> str:
    if args.teacher is not None:
        return args.teacher if args.teacher == "scripted" else str(Path(args.teacher))
    shipped = shipped_data_dir() / "policies" / args.task / "teacher"
    if not (shipped / "teacher.zip").is_file():
        raise ValueError(f"teacher: no shipped {args.task} teacher at {str(shipped)!r}; pass --teacher PATH "
                         "(a `tars train teacher` folder) or --teacher scripted")
    return str(shipped)


def add_train_vta_arguments(parser: argparse.ArgumentParser) -> None:
    """``tars train vta --task T [--teacher PATH] [--label contact|hindsight] [--out DIR] [--resume] ...``."""
    from policy.learn.vta import VTAConfig

    _add_common(parser, "vta")
    add_config_arguments(parser.add_argument_group("training (VTAConfig)"), VTAConfig)


def run_train_vta(args: argparse.Namespace) -> int:
    """Record, label and train a VTA; print its held-out metrics."""
    from policy.learn.vta import VTAConfig, train_vta

    config = config_from_arguments(VTAConfig, args)
    out = args.out or Path("out/vta") / f"{args.task}-{config.label}"
    info = train_vta(args.task, config, out, _teacher(args), resume=args.resume, command=command_line())
    own = info["metrics"]["own"]
    print(f"{args.task} VTA ({config.label} label): {info['steps']} steps, {info['wall_s'] / 60:.1f} min; held-out "
          f"AUROC {own['auroc']:.3f}, precision {own['precision']:.3f}, recall {own['recall']:.3f} at 0.5 "
          f"({own['positives']} positives of {own['points']} points)")
    if "camera_hindsight" in info["metrics"]:
        camera = info["metrics"]["camera_hindsight"]
        print(f"  camera points against the hindsight label: AUROC {camera['auroc']:.3f}, precision "
              f"{camera['precision']:.3f}, recall {camera['recall']:.3f}")
    print(f"wrote {out / 'vta.pt'}, {out / 'config.json'}, {out / 'training.csv'}, {out / 'affordance.png'}")
    return 0


def add_train_student_arguments(parser: argparse.ArgumentParser) -> None:
    """``tars train student --task T [--teacher PATH] [--vta PATH] [--init DIR] [--aggregate RUN ...] [--points N]
    [--out DIR] [--resume] ...``."""
    from policy.learn.dagger import StudentConfig

    _add_common(parser, "students")
    parser.add_argument("--vta", default=None, help="affordance network folder (`tars train vta`); default: none "
                                                    "(affordance 1 on every point)")
    parser.add_argument("--init", default=None, help="student folder whose weights start the network (same network, "
                                                     "points, ablations and --vta); default: from scratch")
    parser.add_argument("--aggregate", nargs="+", default=(), metavar="RUN",
                        help="earlier DAgger run folders (same task, teacher weights, --vta and cloud) whose "
                             "checkpointed samples start the buffer: DAgger's aggregated dataset")
    add_config_arguments(parser.add_argument_group("training (StudentConfig)"), StudentConfig)


def run_train_student(args: argparse.Namespace) -> int:
    """Train or resume a student; print the best evaluation and the wall time."""
    from policy.learn.dagger import StudentConfig, train_student

    config = config_from_arguments(StudentConfig, args)
    out = args.out or Path("out/students") / args.task
    vta = None if args.vta is None else str(Path(args.vta))
    init = None if args.init is None else str(Path(args.init))
    aggregate = tuple(str(Path(run)) for run in args.aggregate)
    state = train_student(args.task, config, out, _teacher(args), vta, resume=args.resume, command=command_line(),
                          init=init, aggregate=aggregate)
    best = state["best"]
    print(f"{args.task} student: {state['steps']} DAgger steps, {state['updates']} updates, "
          f"{state['wall_s'] / 60:.1f} min of training; best evaluation {100 * best['eval_success']:.0f}% success "
          f"({config.eval_episodes} episodes) at {best['steps']} steps, {best['wall_s'] / 60:.1f} min")
    print(f"wrote {out / 'student.pt'}, {out / 'training.csv'}, {out / 'learning_curve.png'}")
    return 0


def add_train_consistency_arguments(parser: argparse.ArgumentParser) -> None:
    """``tars train consistency --init DIR [--target-student DIR] --out DIR [--resume] ...``."""
    from policy.learn.consistency import ConsistencyConfig

    parser.add_argument("--init", type=Path, required=True,
                        help="the trained student folder to start from and to collect with")
    parser.add_argument("--target-student", type=Path, default=None,
                        help="the student folder whose full-cloud codes the encoder learns (same network, cloud "
                             "and VTA; default: --init)")
    parser.add_argument("--out", type=Path, required=True, help="output student folder")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    add_config_arguments(parser.add_argument_group("training (ConsistencyConfig)"), ConsistencyConfig)


def run_train_consistency(args: argparse.Namespace) -> int:
    """Fine-tune a student's encoder for the sparse cloud; print the code errors and the wall time."""
    from policy.learn.consistency import ConsistencyConfig, train_consistency

    config = config_from_arguments(ConsistencyConfig, args)
    state = train_consistency(args.init, args.out, config, target=args.target_student, resume=args.resume,
                              command=command_line())
    first, last = state["log"][0], state["log"][-1]
    print(f"{state['steps']} samples, {state['updates']} encoder updates, {state['wall_s'] / 60:.1f} min; the sparse "
          f"cloud's code error (over the code's variance, the first samples): target encoder "
          f"{state['target_sparse_error']:.4f}, start {first['sparse_code_error']:.4f}, now "
          f"{last['sparse_code_error']:.4f} (full cloud {last['full_code_error']:.4f})")
    print(f"wrote {args.out / 'student.pt'}, {args.out / 'training.csv'}, {args.out / 'learning_curve.png'}")
    return 0


def add_train_average_arguments(parser: argparse.ArgumentParser) -> None:
    """``tars train average --students DIR DIR [...] [--weights W W ...] --out DIR``."""
    parser.add_argument("--students", type=Path, nargs="+", required=True,
                        help="student folders of one network, cloud and VTA (e.g. a student and the consistency "
                             "rounds fine-tuned from it), at least two")
    parser.add_argument("--weights", type=float, nargs="+", default=None,
                        help="one positive weight per student, normalised to sum 1 (default: equal)")
    parser.add_argument("--out", type=Path, required=True, help="output student folder")


def run_train_average(args: argparse.Namespace) -> int:
    """Average students' weights into one student folder; print the shares."""
    from policy.learn.averaging import average_students

    record = average_students(args.students, args.out, args.weights, command=command_line())
    shares = ", ".join(f"{path} {share:.3f}" for path, share in zip(record["students"], record["shares"]))
    print(f"averaged {len(record['students'])} students ({shares}); wrote {args.out / 'student.pt'}, "
          f"{args.out / 'config.json'}, {args.out / 'reference.json'}")
    return 0

"""The ``tars`` command line: one console script, one subcommand per job.

Each subcommand's arguments and work live beside the code they drive; this module only
wires them together and imports each lazily, so ``tars --help`` stays fast and a missing
optional extra only affects the commands that need it.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# The estimators' dense work is small (3 x 3 blocks, sparse solves): a multi-threaded BLAS
# only adds contention. Set before numpy loads; an explicit setting by the user wins.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

# (command words, module, add-arguments function, run function, help)
COMMANDS = [
    (("demo",), "policy.demo", "add_demo_arguments", "run_demo",
     "the main job on shipped data: calibrate, estimate, compare with ground truth"),
    (("simulate", "bubble"), "tactile.sim.bubble_commands", "add_simulate_bubble_arguments",
     "run_simulate_bubble", "simulate soft-bubble presses in MuJoCo and write recordings"),
    (("simulate", "gelsight"), "tactile.gelsight.commands", "add_simulate_arguments", "run_simulate",
     "generate a GelSight Mini dataset from simulated presses"),
    (("calibrate",), "calibration.commands", "add_calibrate_arguments", "run_calibrate",
     "fit a soft bubble's stiffness, Poisson ratio and sparsity to F/T ground truth"),
    (("estimate",), "calibration.commands", "add_estimate_arguments", "run_estimate",
     "estimate forces for every frame of a soft-bubble recording"),
    (("train", "gelsight"), "calibration.gelsight_commands", "add_train_arguments", "run_train",
     "train the GelSight wrench CNN"),
    (("evaluate", "gelsight"), "tactile.gelsight.commands", "add_evaluate_arguments", "run_evaluate",
     "evaluate the GelSight pipeline on a dataset"),
    (("train", "teacher"), "policy.commands", "add_train_teacher_arguments", "run_train_teacher",
     "train a SAC teacher on a task's privileged state (resumable)"),
    (("train", "vta"), "policy.student_commands", "add_train_vta_arguments", "run_train_vta",
     "train the visuo-tactile affordance network (VTA) on a teacher's rollouts (resumable)"),
    (("train", "student"), "policy.student_commands", "add_train_student_arguments", "run_train_student",
     "distil a teacher into the point-cloud student (VTP) with DAgger (resumable)"),
    (("train", "consistency"), "policy.student_commands", "add_train_consistency_arguments",
     "run_train_consistency", "fine-tune a student's encoder to read the 4x sparser cloud as the full one (resumable)"),
    (("train", "average"), "policy.student_commands", "add_train_average_arguments", "run_train_average",
     "average the weights of students fine-tuned from one another into one student"),
    (("evaluate", "policy"), "policy.commands", "add_evaluate_policy_arguments", "run_evaluate_policy",
     "evaluate a policy (scripted, a teacher or a student) on seeded episodes"),
    (("evaluate", "gap"), "policy.commands", "add_evaluate_gap_arguments", "run_evaluate_gap",
     "the paired success gap between evaluations on the same seeds, with its 95% interval"),
    (("tables",), "policy.experiments.commands", "add_tables_arguments", "run_tables",
     "train and evaluate the missing cells of one of the paper's tables (resumable, cached)"),
    (("render",), "policy.envs.commands", "add_render_arguments", "run_render",
     "render an episode of a manipulation task (scripted controller) to PNG frames"),
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tars", description="TARS tactile: tactile force estimation "
                                     "and visuo-tactile manipulation.")
    top = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    groups: dict[str, argparse._SubParsersAction] = {}
    for words, module, add_name, run_name, help_text in COMMANDS:
        if len(words) == 1:
            sub = top.add_parser(words[0], help=help_text, description=help_text)
        else:
            if words[0] not in groups:
                targets = "/".join(w[1] for w, *_ in COMMANDS if w[0] == words[0] and len(w) > 1)
                group = top.add_parser(words[0], help=f"{words[0]} ({targets})")
                groups[words[0]] = group.add_subparsers(dest="target", metavar="TARGET", required=True)
            sub = groups[words[0]].add_parser(words[1], help=help_text, description=help_text)
        sub.set_defaults(_module=module, _run=run_name)
        getattr(importlib.import_module(module), add_name)(sub)
    return parser


EXIT_ERROR = 1  # an operating-system failure (disk full, permission) or an unexpected one
EXIT_INPUT = 2  # bad input: an argument, a file's content, a recording (argparse's code too)
EXIT_SIGNAL = 128  # plus the signal number: 130 after Ctrl-C, 143 after SIGTERM


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split())
    return text or type(error).__name__


OWN_PACKAGES = ("fem", "tactile", "calibration", "policy")


def _missing_extra(error: BaseException) -> bool:
    """Whether ``error`` is a module outside this project that is not installed (an optional
    extra: torch, mujoco, ...), met when a command's module loads or when its work imports it."""
    return isinstance(error, ModuleNotFoundError) and (error.name or "").partition(".")[0] not in OWN_PACKAGES


def _extra_hint(name: str, error: BaseException) -> str:
    return (f"{name}: error: this command needs an optional part that is not installed ({_one_line(error)}); "
            "install the project with its extras: pip install -e '.[all]'")


def _describe_os_error(error: OSError) -> str:
    if error.filename is not None:
        reason = error.strerror or type(error).__name__
        target = f"{error.filename}" + (f" -> {error.filename2}" if error.filename2 else "")
        return f"{target}: {reason}"
    return _one_line(error)


def main(argv: list[str] | None = None) -> int:
    """Run one ``tars`` command; every failure it can foresee ends with one line on stderr and a
    non-zero exit: bad input (``ValueError``: arguments, files, recordings; a missing file or a
    folder where a file is wanted) 2, another operating-system error (permission, disk full) 1,
    Ctrl-C 130 and SIGTERM 143 (both leave any earlier output as it was: `tactile.files`), a
    missing optional extra 1 with the install line, and anything else 1 with a hint
    (``TARS_TRACEBACK=1`` shows the traceback)."""
    import signal
    import threading

    from tactile.commands import Terminated, raise_terminated

    parser = build_parser()
    args = parser.parse_args(argv)
    name = "tars " + " ".join(w for w in (args.command, getattr(args, "target", None)) if w)
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, raise_terminated)
    try:
        try:
            run = getattr(importlib.import_module(args._module), args._run)
        except ImportError as error:  # a missing extra, or one whose own libraries fail to load
            print(_extra_hint(name, error), file=sys.stderr)
            return EXIT_ERROR
        result = run(args)
    except KeyboardInterrupt as interrupt:
        number = interrupt.signal if isinstance(interrupt, Terminated) else signal.SIGINT
        print(f"{name}: interrupted by {signal.Signals(number).name}; nothing half-written is left (outputs are "
              "written whole or not at all)", file=sys.stderr)
        return EXIT_SIGNAL + int(number)
    except ValueError as error:  # every input check raises ValueError or a subclass
        print(f"{name}: error: {_one_line(error)}", file=sys.stderr)
        return EXIT_INPUT
    except OSError as error:
        print(f"{name}: error: {_describe_os_error(error)}", file=sys.stderr)
        path_error = isinstance(error, (FileNotFoundError, IsADirectoryError, NotADirectoryError))
        return EXIT_INPUT if path_error else EXIT_ERROR
    except MemoryError:
        print(f"{name}: error: out of memory", file=sys.stderr)
        return EXIT_ERROR
    except Exception as error:  # noqa: BLE001 - the last line of defence: one line, not a traceback
        if _missing_extra(error):  # imported by the command's work (e.g. torch by tars train gelsight)
            print(_extra_hint(name, error), file=sys.stderr)
            return EXIT_ERROR
        if os.environ.get("TARS_TRACEBACK"):
            raise
        print(f"{name}: unexpected error: {type(error).__name__}: {_one_line(error)} (this is a bug; set "
              "TARS_TRACEBACK=1 to see where)", file=sys.stderr)
        return EXIT_ERROR
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())

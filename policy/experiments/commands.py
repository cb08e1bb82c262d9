"""``tars tables``: train and evaluate every missing cell of one of the paper's tables (resumable)."""

from __future__ import annotations

import argparse
from pathlib import Path

from tactile.commands import command_line, shipped_data_dir


def add_tables_arguments(parser: argparse.ArgumentParser) -> None:
    """``tars tables --table 1|2|3 [--seeds K] [--ray ADDRESS] [--out DIR] [--results DIR] ...``."""
    from policy.experiments.tables import TABLES

    parser.add_argument("--table", type=int, choices=TABLES, required=True, help="which of the paper's tables")
    parser.add_argument("--seeds", type=int, default=1,
                        help="training seeds to run per cell (default: 1); the table pools every seed finished")
    parser.add_argument("--task", action="append", default=None, metavar="T",
                        help="run only this task's cells (repeatable); the table lists the others as missing")
    parser.add_argument("--out", type=Path, default=Path("out/tables"),
                        help="cache of runs and finished cells (default: out/tables); a finished cell is never rerun")
    parser.add_argument("--results", type=Path, default=None,
                        help="where table<N>.json and .png go (default: the source tree's data/results)")
    parser.add_argument("--readme", type=Path, default=None,
                        help="README whose table section is regenerated (default: the source tree's README.md)")
    parser.add_argument("--estimate", action="store_true", help="print what is missing and its estimated time, "
                                                                "then stop (like every run, it first restores "
                                                                "into --out the cells the table JSONs record)")
    parser.add_argument("--report", action="store_true", help="only rewrite the JSON, PNG and README table from "
                                                              "the cells already finished in --out")
    parser.add_argument("--ray", default=None, metavar="ADDRESS",
                        help="spread cells over Ray workers: 'local', 'auto' or a cluster address (--out must be "
                             "on a file system every worker sees)")


def run_tables(args: argparse.Namespace) -> int:
    from policy.envs import TASKS
    from policy.experiments.cells import estimate_seconds
    from policy.experiments.tables import (all_cells, layout, missing_teachers, render_markdown, report_layout,
                                          restore_cells, run_table, update_readme, write_table)

    for task in args.task or ():
        if task not in TASKS:
            raise ValueError(f"task: expected one of {sorted(TASKS)}, got {task!r}")
    results = args.results or shipped_data_dir() / "results"
    readme = args.readme or shipped_data_dir().parent / "README.md"
    if args.estimate or args.report:
        restore_cells(args.table, args.out, results)
    if args.estimate:
        cells = all_cells(layout(args.table, args.seeds))
        blocked = missing_teachers(cells)
        for cell in cells:
            if cell.task in blocked:
                print(f"blocked    {cell.describe()}: no {cell.task} teacher")
        runnable = [cell for cell in cells if cell.task not in blocked]
        estimates = estimate_seconds(runnable, args.out)
        for cell, seconds in zip(runnable, estimates):
            print(f"{'done' if seconds == 0 else f'{seconds / 60:5.0f} min'}  {cell.describe()}")
        print(f"total: {sum(estimates) / 3600:.1f} h, one cell at a time (work that cells share counted once)")
        return 0
    if args.report:
        payload = write_table(args.table, report_layout(args.table), args.out, results, command_line())
    else:
        payload = run_table(args.table, args.out, results, args.seeds, tasks=set(args.task) if args.task else None,
                            ray_address=args.ray, command=command_line())
    print(render_markdown(payload), end="")
    print(f"wrote {results / f'table{args.table}.json'}, {results / f'table{args.table}.png'}")
    if update_readme(readme, payload):
        print(f"updated the table in {readme}")
    return 0

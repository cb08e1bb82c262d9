"""Success against environment steps of teacher runs, side by side (the demonstrations ablation).

Run: ``.venv/bin/python bench/teacher_ablation.py LABEL=RUN_DIR [LABEL=RUN_DIR ...] --out PNG``
where each RUN_DIR was written by ``tars train teacher`` (its ``training.csv``), e.g.
``"with demonstrations=data/policies/Lift/teacher" "without=out/teachers/Lift-no-demos"``.
Prints, per run, the steps and wall time at which the evaluation success first reached 50%,
90% and 100%, and writes one plot of all curves.
"""

import argparse
import csv
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from policy.learn.teacher import plot_learning_curve  # noqa: E402

LEVELS = (0.5, 0.9, 1.0)


def read_log(run: Path) -> list[dict]:
    with open(run / "training.csv", newline="") as stream:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(stream)]


def first_reaching(log: list[dict], level: float) -> str:
    for row in log:
        if row["eval_success"] >= level:
            return f"{row['steps'] / 1e3:.0f}k steps ({row['wall_s'] / 60:.0f} min)"
    return f"not within {log[-1]['steps'] / 1e3:.0f}k steps" if log else "no evaluations"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="LABEL=RUN_DIR")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--title", default="teacher learning curves")
    args = parser.parse_args()
    runs = {}
    for item in args.runs:
        label, _, directory = item.partition("=")
        if not directory:
            parser.error(f"expected LABEL=RUN_DIR, got {item!r}")
        runs[label] = read_log(Path(directory))
    for label, log in runs.items():
        print(f"{label}: " + "; ".join(f"{int(100 * level)}% at {first_reaching(log, level)}" for level in LEVELS))
    print(f"wrote {plot_learning_curve(args.out, runs, args.title)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

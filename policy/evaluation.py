"""Evaluating any policy on seeded episodes: a summary, one row per episode, a table and a plot.

`evaluate` runs ``episodes`` episodes on seeds ``seed, seed + 1, ...`` (evaluation seeds, below
the training blocks of `policy.seeds`) and `write_evaluation` writes ``evaluation.json``,
``episodes.csv``, ``evaluation.md`` and ``evaluation.png`` into a folder, each atomically.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from policy import seeds as seed_ranges
from policy.rollout.episodes import Episode, PolicySpec, collect
from tactile.files import csv_text, save_figure_atomic, write_json_atomic, write_text_atomic

FORMAT_VERSION = 1
GAMMA = 0.99  # discount of the reported discounted return
OBJECT_TASKS = ("Lift", "PickPlace")  # the tasks whose object `PolicySpec.object_name` may replace


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval of a success rate."""
    if trials == 0:
        return (0.0, 1.0)
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarise(task: str, policy: str, seed: int, episodes: list[Episode], deterministic: bool) -> dict:
    """The ``evaluation.json`` payload of ``episodes``."""
    successes = sum(e.success for e in episodes)
    succeeded = [e for e in episodes if e.success]
    low, high = wilson_interval(successes, len(episodes))
    return {
        "format_version": FORMAT_VERSION, "task": task, "policy": policy, "episodes": len(episodes),
        "successes": int(successes), "success_rate": successes / len(episodes), "success_interval_95": [low, high],
        "mean_return": float(np.mean([e.discounted_return() for e in episodes])),
        "mean_discounted_return": float(np.mean([e.discounted_return(GAMMA) for e in episodes])),
        "mean_length": float(np.mean([e.length for e in episodes])), "seed": seed,
        "seeds": [seed, seed + len(episodes) - 1], "deterministic": deterministic,
        "max_pad_force_n": float(max(e.max_pad_force for e in episodes)),
        "successes_with_both_pads_while_rising": int(sum(e.both_pads_while_rising for e in succeeded)),
        "successes_with_both_pads_at_end": int(sum(e.both_pads_at_end for e in succeeded)),
    }


def evaluate(task: str, spec: PolicySpec, episodes: int, seed: int, ray_address: str | None = None,
             progress: bool = True) -> tuple[dict, list[Episode]]:
    """Run ``episodes`` episodes of ``spec`` on ``task``; returns the summary and the episodes."""
    if episodes < 1:
        raise ValueError(f"episodes: expected at least 1, got {episodes}")
    seed_ranges.check_evaluation_seed(seed, episodes)
    if spec.object_name is not None and task not in OBJECT_TASKS:
        raise ValueError(f"object_name: only {' and '.join(OBJECT_TASKS)} have a free object to swap; got "
                         f"{spec.object_name!r} for {task}")
    spec.environment()  # a setting the policy cannot take fails before any episode runs
    runs = collect(task, spec, range(seed, seed + episodes), ray_address=ray_address, progress=progress)
    summary = summarise(task, spec.name, seed, runs, spec.deterministic)
    summary.update(downsample=spec.downsample, tactile_source=spec.tactile_source, object_name=spec.object_name)
    if spec.gelsight_model is not None:
        summary["gelsight_model"] = spec.gelsight_model
    return summary, runs


def episodes_csv(episodes: list[Episode]) -> str:
    rows = [e.row(GAMMA) for e in episodes]
    return csv_text(rows[0], rows)


def markdown_table(summary: dict) -> str:
    low, high = summary["success_interval_95"]
    return ("| task | policy | episodes | success | 95% interval | mean return | mean length |\n"
            "|---|---|---|---|---|---|---|\n"
            f"| {summary['task']} | {summary['policy']} | {summary['episodes']} | "
            f"{summary['successes']}/{summary['episodes']} ({100 * summary['success_rate']:.0f}%) | "
            f"{100 * low:.0f}-{100 * high:.0f}% | {summary['mean_return']:.1f} | {summary['mean_length']:.1f} |\n")


def plot_episodes(path: Path, summary: dict, episodes: list[Episode]) -> Path:
    """Return and length of every episode, successes and failures apart."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    for success, colour, label in ((True, "C2", "success"), (False, "C3", "failure")):
        chosen = [e for e in episodes if e.success == success]
        axes[0].plot([e.seed for e in chosen], [e.discounted_return() for e in chosen], "o", color=colour,
                     markersize=3, label=f"{label} ({len(chosen)})")
        axes[1].plot([e.seed for e in chosen], [e.length for e in chosen], "o", color=colour, markersize=3)
    axes[0].set_xlabel("episode seed")
    axes[0].set_ylabel("return")
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("episode seed")
    axes[1].set_ylabel("length (steps)")
    figure.suptitle(f"{summary['task']}, {summary['policy']}: {summary['successes']}/{summary['episodes']} "
                    "successes", fontsize=10)
    figure.tight_layout()
    try:
        return save_figure_atomic(figure, path, dpi=100)
    finally:
        plt.close(figure)


def write_evaluation(out, summary: dict, episodes: list[Episode], command: str = "") -> list[Path]:
    """Write the evaluation's four files into ``out`` (other files there are left alone, so the
    folder may be the policy's own); ``evaluation.json`` goes last."""
    out = Path(out)
    written = [write_text_atomic(out / "episodes.csv", episodes_csv(episodes)),
               write_text_atomic(out / "evaluation.md", markdown_table(summary)),
               plot_episodes(out / "evaluation.png", summary, episodes)]
    return written + [write_json_atomic(out / "evaluation.json", {**summary, "command": command})]

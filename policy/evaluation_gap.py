"""How far apart two evaluations on the same seeds are: the paired success gap and its interval.

Two evaluations of one task on the same seeds start every episode from the same state (the DS
test against the full cloud, the GelSight pads against the geometric ones), so their outcomes
are paired: only the episodes where exactly one of them succeeds tell them apart. The gap is
``(first only - second only) / episodes``, and its 95% interval is Tango's score interval for
paired proportions (Tango, "Equivalence test and confidence interval for the difference in
proportions for the paired-sample design", Statistics in Medicine 17, 1998): narrower than two
unpaired intervals when the runs agree on most episodes, inside [-1, 1], and of a finite width
even when no episode tells the runs apart (where Newcombe's hybrid interval can shrink to a point).

`read_outcomes` reads an evaluation folder (`policy.evaluation.write_evaluation`), `paired_gap`
compares two; ``tars evaluate gap --first DIR... --second DIR...`` prints each pair and their
pool.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path



@dataclass(frozen=True)
class Outcomes:
    """One evaluation's episodes: ``successes`` maps each seed to whether it succeeded."""

    folder: str
    task: str
    successes: dict[int, bool]


@dataclass(frozen=True)
class PairedGap:
    """Two evaluations' outcomes on the same ``episodes`` seeds.

    Attributes:
        both, first_only, second_only, neither: episode counts.
        gap: (first's success rate - second's), in [-1, 1].
        interval: the gap's 95% interval (Tango's score interval).
    """

    episodes: int
    both: int
    first_only: int
    second_only: int
    neither: int
    gap: float
    interval: tuple[float, float]

    @property
    def first_successes(self) -> int:
        return self.both + self.first_only

    @property
    def second_successes(self) -> int:
        return self.both + self.second_only


def read_outcomes(folder) -> Outcomes:
    """The outcomes in an evaluation folder (``evaluation.json`` and ``episodes.csv``).

    Raises:
        ValueError: when either file is missing, unreadable or disagrees with the other.
    """
    folder = Path(folder)
    try:
        summary = json.loads((folder / "evaluation.json").read_text())
        with open(folder / "episodes.csv", newline="") as handle:
            rows = list(csv.DictReader(handle))
        successes = {int(row["seed"]): bool(int(row["success"])) for row in rows}
        task, count = summary["task"], int(summary["successes"])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ValueError(f"{folder}: not an evaluation folder (evaluation.json and episodes.csv of "
                         f"`tars evaluate policy --out`): {type(error).__name__}: {error}") from error
    if len(successes) != len(rows) or sum(successes.values()) != count:
        raise ValueError(f"{folder}: episodes.csv ({len(rows)} rows, {sum(successes.values())} successes) does not "
                         f"match evaluation.json ({count} successes) or repeats a seed")
    return Outcomes(str(folder), task, successes)


def paired_gap(first: dict[int, bool], second: dict[int, bool]) -> PairedGap:
    """The paired gap between two seed -> success maps over the same seeds.

    Raises:
        ValueError: on no episodes, or when the two were not run on the same seeds.
    """
    if set(first) != set(second):
        only = sorted(set(first) ^ set(second))
        raise ValueError(f"the two evaluations were not run on the same seeds ({len(first)} and {len(second)} "
                         f"episodes; {len(only)} seeds in one only, first {only[0]}): pair runs with the same "
                         "--seed and --episodes")
    if not first:
        raise ValueError("no episodes to compare")
    both = sum(first[s] and second[s] for s in first)
    first_only = sum(first[s] and not second[s] for s in first)
    second_only = sum(second[s] and not first[s] for s in first)
    n = len(first)
    neither = n - both - first_only - second_only
    return PairedGap(n, both, first_only, second_only, neither, (first_only - second_only) / n,
                     tango_interval(first_only, second_only, n))


def tango_interval(first_only: int, second_only: int, episodes: int, z: float = 1.959964) -> tuple[float, float]:
    """95% score interval of the difference of two paired success rates (Tango 1998).

    The gaps ``d`` whose score statistic ``(b - c - n d) / sqrt(n (2 q(d) + d (1 - d)))`` lies
    within ``+-z``: ``b``, ``c`` the discordant counts (``first_only``, ``second_only``), ``n`` the
    episodes, and ``q(d)`` the maximum-likelihood P(second only) under that gap, the root of
    ``2n q^2 + B q + C`` with ``B = -b - c + (2n - b + c) d`` and ``C = -c d (1 - d)``.
    The statistic falls with ``d``, so each end is one root on its side of ``(b - c) / n``.
    """
    from scipy.optimize import brentq

    b, c, n = first_only, second_only, episodes
    if not (0 <= b and 0 <= c and b + c <= n and n > 0):
        raise ValueError(f"counts: expected 0 <= first_only + second_only <= episodes, episodes > 0; got "
                         f"{first_only}, {second_only} and {episodes}")
    point = (b - c) / n

    def score(d: float) -> float:
        quadratic_b = -b - c + (2 * n - b + c) * d
        q = (math.sqrt(quadratic_b**2 + 8 * n * c * d * (1 - d)) - quadratic_b) / (4 * n)
        spread, excess = n * (2 * q + d * (1 - d)), b - c - n * d
        if excess == 0.0:  # at the point estimate (0 / 0 when no episode is discordant: the limit is 0)
            return 0.0
        return excess / math.sqrt(spread) if spread > 0 else math.copysign(math.inf, excess)

    edge = 1.0 - 1e-12
    low = -1.0 if score(-edge) <= z else brentq(lambda d: score(d) - z, -edge, point, xtol=1e-12)
    high = 1.0 if score(edge) >= -z else brentq(lambda d: score(d) + z, point, edge, xtol=1e-12)
    return (low, high)


def gap_table(pairs: list[tuple[Outcomes, Outcomes]]) -> str:
    """A markdown table: one row per pair, then their pool (when more than one), in points."""
    lines = ["| first | second | seeds | first | second | first only | second only | gap (points) | 95% interval |",
             "|---|---|---|---|---|---|---|---|---|"]
    pooled_first: dict[int, bool] = {}
    pooled_second: dict[int, bool] = {}
    for first, second in pairs:
        if first.task != second.task:
            raise ValueError(f"{first.folder} is {first.task} and {second.folder} is {second.task}: compare "
                             "evaluations of one task")
        if set(first.successes) & set(pooled_first):
            raise ValueError(f"{first.folder}: its seeds overlap an earlier pair's, so the pool would count "
                             "episodes twice")
        gap = paired_gap(first.successes, second.successes)
        lines.append(_row(first.folder, second.folder, _seed_span(first.successes), gap))
        pooled_first.update(first.successes)
        pooled_second.update(second.successes)
    if len(pairs) > 1:
        lines.append(_row("all of the above", "", f"{len(pooled_first)} episodes",
                          paired_gap(pooled_first, pooled_second)))
    return "\n".join(lines) + "\n"


def _seed_span(successes: dict[int, bool]) -> str:
    seeds = sorted(successes)
    contiguous = seeds == list(range(seeds[0], seeds[0] + len(seeds)))
    return f"{seeds[0]}-{seeds[-1]}" if contiguous else f"{len(seeds)} seeds from {seeds[0]}"


def _row(first: str, second: str, seeds: str, gap: PairedGap) -> str:
    low, high = gap.interval
    return (f"| {first} | {second} | {seeds} | {gap.first_successes}/{gap.episodes} | "
            f"{gap.second_successes}/{gap.episodes} | {gap.first_only} | {gap.second_only} | {100 * gap.gap:.1f} | "
            f"{100 * low:.1f} to {100 * high:.1f} |")

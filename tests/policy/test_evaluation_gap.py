"""The paired success gap (`policy.evaluation_gap`, ``tars evaluate gap``): the interval's coverage
and its large-sample limit, and the folders it refuses."""

import json
import math

import numpy as np
import pytest

from policy.cli import main
from policy.evaluation_gap import paired_gap, read_outcomes, tango_interval


def correlated_counts(p1, p2, n, repeats, rng):
    """(repeats, 4) counts [both, first only, second only, neither] of positively correlated pairs."""
    both = 0.9 * min(p1, p2) + 0.1 * p1 * p2
    return rng.multinomial(n, [both, p1 - both, p2 - both, 1.0 - p1 - p2 + both], size=repeats)


@pytest.mark.parametrize("p1, p2, n", [(0.8, 0.7, 100), (0.5, 0.45, 300)])
def test_interval_covers_the_true_gap_about_95_percent_of_the_time(p1, p2, n):
    # Strongly correlated pairs (as a policy's full and thinned clouds are): two unpaired Wilson
    # intervals combined (Newcombe's hybrid with the correlation set to 0) cover > 99.9% here.
    counts = correlated_counts(p1, p2, n, 4000, np.random.default_rng(0))
    covered = np.mean([low <= p1 - p2 <= high for low, high in (tango_interval(c[1], c[2], n) for c in counts)])
    assert 0.93 <= covered <= 0.975


def test_interval_tends_to_the_normal_one_for_many_episodes():
    both, first_only, second_only, neither = 60_000, 9_000, 6_000, 25_000
    n = both + first_only + second_only + neither
    gap = (first_only - second_only) / n
    half = 1.959964 * math.sqrt((first_only + second_only) / n**2 - (first_only - second_only) ** 2 / n**3)
    low, high = tango_interval(first_only, second_only, n)
    assert low == pytest.approx(gap - half, abs=2e-4) and high == pytest.approx(gap + half, abs=2e-4)


def test_interval_stays_inside_the_possible_gaps_at_the_extremes():
    low, high = tango_interval(20, 0, 20)  # the first always, the second never
    assert 0.0 < low < 1.0 and high == 1.0
    low, high = tango_interval(0, 0, 100)  # identical runs: 0 inside, and a width of ~3.7 points each side
    assert low == pytest.approx(-high) and 0.03 < high < 0.045
    with pytest.raises(ValueError, match="counts"):
        tango_interval(60, 50, 100)


def test_paired_gap_counts_the_discordant_episodes():
    first = {0: True, 1: True, 2: False, 3: True, 4: False}
    second = {0: True, 1: False, 2: True, 3: False, 4: False}
    gap = paired_gap(first, second)
    assert (gap.both, gap.first_only, gap.second_only, gap.neither) == (1, 2, 1, 1)
    assert gap.gap == pytest.approx(0.2) and gap.first_successes == 3 and gap.second_successes == 2
    with pytest.raises(ValueError, match="same seeds"):
        paired_gap(first, {**second, 5: True})


def write_evaluation_folder(folder, task, outcomes):
    """An evaluation folder as `tars evaluate policy --out` writes one (the fields read here)."""
    folder.mkdir(parents=True)
    rows = ["seed,success,length,return,discounted_return,max_pad_force_n,both_pads_while_rising,both_pads_at_end"]
    rows += [f"{seed},{int(success)},100,1.0,0.5,1.0,0,0" for seed, success in outcomes.items()]
    (folder / "episodes.csv").write_text("\n".join(rows) + "\n")
    (folder / "evaluation.json").write_text(json.dumps({"task": task, "policy": "p", "successes": sum(outcomes.values())}))
    return folder


def test_gap_command_prints_each_pair_and_their_pool(tmp_path, capsys):
    rng = np.random.default_rng(1)
    blocks = [range(0, 40), range(100, 140)]
    firsts, seconds = [], []
    for k, seeds in enumerate(blocks):
        full = {s: bool(rng.random() < 0.8) for s in seeds}
        thinned = {s: full[s] and bool(rng.random() < 0.85) for s in seeds}
        firsts.append(write_evaluation_folder(tmp_path / f"full{k}", "Lift", full))
        seconds.append(write_evaluation_folder(tmp_path / f"ds{k}", "Lift", thinned))
    assert main(["evaluate", "gap", "--first", *map(str, firsts), "--second", *map(str, seconds)]) == 0
    table = capsys.readouterr().out.splitlines()
    assert len(table) == 5 and "| 0-39 |" in table[2] and "| 100-139 |" in table[3] and "80 episodes" in table[4]
    outcomes = [read_outcomes(folder).successes for folder in (*firsts, *seconds)]
    pooled = paired_gap({**outcomes[0], **outcomes[1]}, {**outcomes[2], **outcomes[3]})
    assert f"| {100 * pooled.gap:.1f} |" in table[4] and pooled.second_only == 0


def test_gap_command_refuses_unpaired_or_broken_folders(tmp_path, capsys):
    a = write_evaluation_folder(tmp_path / "a", "Lift", {0: True, 1: False})
    shifted = write_evaluation_folder(tmp_path / "b", "Lift", {1: True, 2: False})
    other_task = write_evaluation_folder(tmp_path / "c", "PickPlace", {0: True, 1: True})
    broken = write_evaluation_folder(tmp_path / "d", "Lift", {0: True, 1: True})
    (broken / "evaluation.json").write_text(json.dumps({"task": "Lift", "policy": "p", "successes": 1}))
    cases = [(["--first", str(a), "--second", str(shifted)], "same seeds"),
             (["--first", str(a), "--second", str(other_task)], "one task"),
             (["--first", str(a), str(a), "--second", str(a), str(a)], "overlap"),
             (["--first", str(a), "--second", str(a), str(a)], "as many folders"),
             (["--first", str(a), "--second", str(broken)], "does not match"),
             (["--first", str(a), "--second", str(tmp_path / "missing")], "not an evaluation folder")]
    for arguments, message in cases:
        assert main(["evaluate", "gap", *arguments]) == 2
        assert message in capsys.readouterr().err


@pytest.mark.parametrize("first_only, second_only, episodes", [(18, 4, 100), (16, 10, 100), (50, 23, 300), (3, 0, 20)])
def test_interval_ends_are_where_the_score_statistic_reaches_z(first_only, second_only, episodes):
    # Independent of the closed-form root: at each end, P(second only) maximises the multinomial
    # likelihood under that gap numerically, and the score statistic there is -+1.96.
    from scipy.optimize import minimize_scalar

    b, c, n = first_only, second_only, episodes

    def score(d):
        concordant = n - b - c

        def negative_log_likelihood(q):
            return -(b * np.log(q + d) + (c * np.log(q) if c else 0.0) + concordant * np.log(1 - 2 * q - d))

        low, high = max(0.0, -d) + 1e-12, (1 - d) / 2 - 1e-12
        q = minimize_scalar(negative_log_likelihood, bounds=(low, high), method="bounded",
                            options={"xatol": 1e-13}).x
        return (b - c - n * d) / np.sqrt(n * (2 * q + d - d * d))

    low, high = tango_interval(b, c, n)
    assert score(low) == pytest.approx(1.959964, abs=1e-4) and score(high) == pytest.approx(-1.959964, abs=1e-4)

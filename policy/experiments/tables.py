"""The paper's three tables: which cells each needs, running them, and their JSON, Markdown and PNG.

- Table I: success of TARS, RS, VA and PN+MLP on the four tasks, and TARS tested on 4x fewer
  points (DS).
- Table II: Lift trained on the light bulb only, tested on it and on six other objects: TARS,
  vision + affordance and vision only (= PN+MLP without tactile points).
- Table III: Pick and Place success at 25, 50, 75 and 100% of the training budget of its own
  recipe (`LEARNING_CURVE_RECIPE`, one that learns the task): TARS, vision only, vision +
  affordance and vision + tactile (RS).

An entry pools every training seed of its cell that has finished (seeds 0 to
``MAX_SEEDS - 1``): successes over all their episodes, with a 95% Wilson interval, and each
seed's rate beside it. ``--seeds K`` says how many seeds a run trains (the first K); a later run
with fewer keeps the seeds already finished, so tasks may carry different seed counts, and the
Markdown names the count wherever it is above one. `run_table` finishes the missing cells
(`policy.experiments.cells`), writing ``table<N>.json`` after each group of cells that share a
student, so an interrupted run keeps what it finished. `render_markdown` turns the
JSON into the README's table; `update_readme` replaces the text between the table's markers.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from policy.experiments.cells import (LEARNING_CURVE_RECIPE, Cell, definition_hash, estimate_seconds, finished,
                                      recipe_settings, run_cell)
from policy.experiments.methods import get_method
from tactile.files import save_figure_atomic, write_json_atomic, write_text_atomic

TABLE_FORMAT = 1
TABLES = (1, 2, 3)
TASK_ORDER = ("Lift", "PickPlace", "PullDrawer", "OpenDoor")
TABLE_2_OBJECTS = ("light_bulb", "apple", "can", "bottle", "pear", "duck", "egg")  # the first is the training object
TABLE_3_FRACTIONS = (0.25, 0.5, 0.75, 1.0)
TABLE_3_METHODS = ("tars", "vision", "vision-affordance", "rs")  # rows; equal runs start in this order
MAX_SEEDS = 5  # training seeds a cell may have (the students' ``--seed`` range)
TITLES = {1: "Table I: success rate per task", 2: "Table II: Lift, trained on the light bulb, tested on other objects",
          3: "Table III: Pick and Place success at points of training"}


def layout(table: int, seeds: int = 1, **cell_settings) -> list[dict]:
    """The entries of ``table``: each ``{"row", "column", "method", "cells"}`` with one cell per
    training seed. ``cell_settings`` override `Cell` fields (tests use a tiny recipe)."""
    if table not in TABLES:
        raise ValueError(f"table: expected one of {TABLES}, got {table!r}")
    if isinstance(seeds, bool) or not isinstance(seeds, int) or not 1 <= seeds <= MAX_SEEDS:
        raise ValueError(f"seeds: expected 1 to {MAX_SEEDS} training seeds, got {seeds!r}")

    def entry(row, column, method, **fields):
        merged = {**cell_settings, **fields}
        return {"row": row, "column": column, "method": method,
                "cells": [Cell(method=method, seed=seed, **merged) for seed in range(seeds)]}

    steps = cell_settings.pop("steps", None)
    default_budget = LEARNING_CURVE_RECIPE["steps"] if table == 3 else Cell.steps
    budget = default_budget if steps is None else steps
    entries = []
    if table == 1:
        for method in ("tars", "rs", "va", "pn-mlp"):
            entries += [entry(get_method(method).label, task, method, task=task, steps=budget) for task in TASK_ORDER]
        entries += [entry("TARS (DS)", task, "tars", task=task, steps=budget, downsample=4) for task in TASK_ORDER]
    elif table == 2:
        for method in ("tars", "vision-affordance", "vision"):
            entries += [entry(get_method(method).label, name, method, task="Lift", steps=budget,
                              object_name=None if name == TABLE_2_OBJECTS[0] else name)
                        for name in TABLE_2_OBJECTS]
    else:
        recipe = {"student": cell_settings.get("student", recipe_settings(LEARNING_CURVE_RECIPE))}
        for method in TABLE_3_METHODS:
            label = "vision + tactile (RS)" if method == "rs" else get_method(method).label
            entries += [entry(label, f"{round(100 * f)}%", method, task="PickPlace", steps=round(f * budget), **recipe)
                        for f in TABLE_3_FRACTIONS]
    return entries


def report_layout(table: int, **cell_settings) -> list[dict]:
    """`layout` with every seed a cell may have: what the table's JSON pools from."""
    return layout(table, MAX_SEEDS, **cell_settings)


def all_cells(entries: list[dict]) -> list[Cell]:
    return [cell for entry in entries for cell in entry["cells"]]


def groups(cells: list[Cell]) -> list[list[Cell]]:
    """Cells grouped by the student run they share, each group in step order (snapshots first)."""
    grouped = defaultdict(list)
    for cell in cells:
        grouped[definition_hash(cell.training_definition())].append(cell)
    return [sorted(group, key=lambda c: (c.steps, c.downsample, c.object_name or "")) for group in grouped.values()]


def cheapest_first(grouped: list[list[Cell]], root) -> list[list[Cell]]:
    """``grouped`` (see `groups`) shortest estimated first, so that a run cut short (a session's
    end) has finished as many cells as its time allowed."""
    return sorted(grouped, key=lambda group: sum(estimate_seconds(group, root)))


def missing_teachers(cells: list[Cell]) -> dict[str, str]:
    """Task -> the reason its cells cannot run (no teacher weights)."""
    from policy.experiments.cells import missing_teacher

    reasons = {}
    for cell in cells:
        reason = missing_teacher(cell)
        if reason:
            reasons.setdefault(cell.task, reason)
    return reasons


def run_table(table: int, root, results, seeds: int = 1, tasks=None, ray_address: str | None = None,
              progress: bool = True, command: str = "", log=print, **cell_settings) -> dict:
    """Finish the first ``seeds`` training seeds of ``table``'s missing cells in ``root`` (only
    those of ``tasks`` when given) and write ``results/table<N>.json`` (and its PNG) from every
    seed finished; returns the table's JSON payload, which lists every entry, finished or not.
    Cells of a task without a teacher are skipped."""
    restore_cells(table, root, results, log, **cell_settings)
    entries = layout(table, seeds, **cell_settings)
    cells = all_cells(entries)
    blocked = missing_teachers(cells)
    for task, reason in blocked.items():
        log(f"table {table}: skipping the {task} cells: {reason}")
    runnable = [cell for cell in cells if cell.task not in blocked and (tasks is None or cell.task in tasks)]
    todo = [cell for cell in runnable if not finished(cell, root)]
    estimate = sum(estimate_seconds(todo, root))
    done = sum(finished(cell, root) for cell in cells)
    selected = "" if tasks is None else f" ({len(runnable)} of them on {', '.join(sorted(tasks))})"
    log(f"table {table}: {len(cells)} cells{selected}, {done} finished, {len(todo)} to run now; estimated "
        f"{estimate / 3600:.1f} h on this machine's measured rates (one cell at a time)")
    reported = report_layout(table, **cell_settings)
    write = lambda: write_table(table, reported, root, results, command)  # noqa: E731
    # A student run keeps a snapshot for every cell of any table that shares it (Table III's
    # points of training), whichever table trains it first.
    sharing = [cell for number in TABLES for cell in all_cells(layout(number, seeds, **cell_settings))]
    if ray_address is None:
        for group in cheapest_first(groups(todo), root):
            for cell in group:
                if progress:
                    log(f"cell: {cell.describe()}")
                run_cell(cell, root, sharing, progress=progress)
            write()
    else:
        _run_on_ray(todo, sharing, root, ray_address, write)
    return write()


def _run_on_ray(todo: list[Cell], cells: list[Cell], root, address: str, write) -> None:
    """One task per VTA and one per group of cells sharing a student, queued cheapest first; a
    group that needs a VTA waits for that VTA's task only, so the others start at once. ``root``
    must be a folder every worker sees (a shared file system)."""
    import ray

    from policy.experiments.cells import cell_vta
    from policy.ray_cluster import join_ray

    join_ray(address)
    train_vta = ray.remote(num_cpus=1)(cell_vta)

    @ray.remote(num_cpus=1)
    def finish(group, *vta_ready):  # Ray runs it once every argument's task has finished
        return [run_cell(cell, root, cells, progress=False) for cell in group]

    vtas, pending = {}, []  # VTA definition hash -> its task; the groups' tasks
    for group in cheapest_first(groups(todo), root):
        definition = group[0].vta_definition()  # a group shares its training, so its VTA
        needs = []
        if definition is not None:
            key = definition_hash(definition)
            if key not in vtas:
                vtas[key] = train_vta.remote(group[0], Path(root), False)
            needs = [vtas[key]]
        pending.append(finish.remote(group, *needs))
    while pending:
        done, pending = ray.wait(pending)
        ray.get(done)
        write()


def entry_result(entry: dict, root) -> dict:
    """An entry's result pooled over its finished cells (``keys``, one per seed; ``finished``
    False while none is)."""
    rows = []
    for cell in entry["cells"]:
        path = Path(root) / "cells" / f"{cell.key()}.json"
        if path.is_file():
            rows.append(json.loads(path.read_text()))
    from policy.evaluation import wilson_interval

    result = {"row": entry["row"], "column": entry["column"], "method": entry["method"],
              "keys": [row["key"] for row in rows], "finished": bool(rows)}
    if rows:
        successes, episodes = sum(r["successes"] for r in rows), sum(r["episodes"] for r in rows)
        result.update(successes=successes, episodes=episodes, success_rate=successes / episodes,
                      success_interval_95=list(wilson_interval(successes, episodes)),
                      seeds=[r["cell"]["seed"] for r in rows], per_seed=[r["success_rate"] for r in rows],
                      training_steps=rows[0]["training"]["student_steps"],
                      training_wall_s=[r["training"]["student_wall_s"] + r["training"]["vta_wall_s"] for r in rows],
                      commands=[[r["training"]["command"], r["evaluation_command"]] for r in rows],
                      cells=rows)
    return result


CELL_RECORD_FIELDS = ("key", "definition", "cell", "successes", "episodes", "success_rate", "training",
                      "evaluation_command")


def recorded_cells(path: Path) -> list[dict]:
    """The finished cells a ``table<N>.json`` records, each checked to carry what
    :func:`entry_result` reads; a file that is not JSON, of another format or missing a field
    raises a ``ValueError`` naming it."""
    try:
        payload = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{path}: not a table JSON ({error})") from None
    if payload.get("format_version") != TABLE_FORMAT or not isinstance(payload.get("entries"), list):
        raise ValueError(f"{path}: expected a table JSON of format_version {TABLE_FORMAT} with 'entries', "
                         f"got format_version {payload.get('format_version')!r}")
    records = [record for entry in payload["entries"] for record in entry.get("cells", [])]
    for record in records:
        missing = [field for field in CELL_RECORD_FIELDS if field not in record]
        if missing:
            raise ValueError(f"{path}: a recorded cell ({record.get('key', 'no key')}) lacks {', '.join(missing)}")
    return records


def restore_cells(table: int, root, results, log=print, **cell_settings) -> int:
    """Write back into ``root/cells`` the finished cells of ``table`` that any
    ``results/table<N>.json`` records (tables share cells) and ``root`` lacks (a fresh clone, a
    cache lost or made elsewhere), so that the table resumes from what is recorded instead of
    rerunning those cells or dropping them from its JSON. Only a record whose key is one of the
    table's current cells, of any seed, comes back (its definition is hashed again, so a changed
    method or recipe makes it stale). Returns how many came back."""
    current = {cell.key() for cell in all_cells(report_layout(table, **cell_settings))}
    restored = 0
    for path in (Path(results) / f"table{number}.json" for number in TABLES):
        if not path.is_file():
            continue
        for record in recorded_cells(path):
            target = Path(root) / "cells" / f"{record['key']}.json"
            if record["key"] not in current or target.is_file():
                continue
            if definition_hash(record["definition"]) != record["key"]:
                raise ValueError(f"{path}: cell {record['key']} does not hash to its key; the file was edited")
            write_json_atomic(target, record)
            restored += 1
    if restored:
        log(f"table {table}: {restored} finished cells restored from {results} into {Path(root) / 'cells'}")
    return restored


def write_table(table: int, entries: list[dict], root, results, command: str = "") -> dict:
    """``results/table<N>.json`` and ``.png`` from the finished cells in ``root`` (``entries``:
    `report_layout`, or a `layout` of fewer seeds to pool only those)."""
    payload = {"format_version": TABLE_FORMAT, "table": table, "title": TITLES[table], "command": command, "rows": list(dict.fromkeys(e["row"] for e in entries)),
               "columns": list(dict.fromkeys(e["column"] for e in entries)),
               "entries": [entry_result(entry, root) for entry in entries]}
    write_json_atomic(Path(results) / f"table{table}.json", payload)
    plot_table(Path(results) / f"table{table}.png", payload)
    return payload


def render_markdown(payload: dict) -> str:
    """The table as Markdown: success % with its 95% interval and episode count, and the number
    of training seeds pooled where above one; '-' where no seed of a cell is finished."""
    cells = {(e["row"], e["column"]): e for e in payload["entries"]}
    lines = [f"| | {' | '.join(payload['columns'])} |", "|---" * (len(payload["columns"]) + 1) + "|"]
    for row in payload["rows"]:
        values = []
        for column in payload["columns"]:
            entry = cells.get((row, column))
            if entry is None or not entry["finished"]:
                values.append("-")
            else:
                low, high = entry["success_interval_95"]
                seeds = len(entry["keys"])
                values.append(f"{100 * entry['success_rate']:.0f}% ({100 * low:.0f}-{100 * high:.0f}, "
                              f"n={entry['episodes']}{f', {seeds} seeds' if seeds > 1 else ''})")
        lines.append(f"| {row} | {' | '.join(values)} |")
    return "\n".join(lines) + "\n"


def readme_markers(table: int) -> tuple[str, str]:
    return f"<!-- table{table}: generated by tars tables from data/results/table{table}.json -->", f"<!-- /table{table} -->"


def update_readme(readme, payload: dict) -> bool:
    """Replace the README's text between the table's markers with `render_markdown`; False when
    the README has no markers for it."""
    readme = Path(readme)
    text = readme.read_text()
    start, end = readme_markers(payload["table"])
    if start not in text or end not in text:
        return False
    before, rest = text.split(start, 1)
    _, after = rest.split(end, 1)
    write_text_atomic(readme, f"{before}{start}\n{render_markdown(payload)}{end}{after}")
    return True


def plot_table(path: Path, payload: dict) -> Path:
    """Grouped bars (one group per column, one bar per row) with the 95% intervals."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    rows, columns = payload["rows"], payload["columns"]
    cells = {(e["row"], e["column"]): e for e in payload["entries"]}
    width = 0.8 / max(1, len(rows))
    figure, axes = plt.subplots(figsize=(max(6.0, 1.1 * len(columns) * max(1, len(rows)) / 2), 3.6))
    for k, row in enumerate(rows):
        x = np.arange(len(columns)) + (k - (len(rows) - 1) / 2) * width
        rate = np.array([cells[(row, c)]["success_rate"] if cells.get((row, c), {}).get("finished") else np.nan
                         for c in columns])
        low = np.array([cells[(row, c)]["success_interval_95"][0] if np.isfinite(r) else np.nan
                        for c, r in zip(columns, rate)])
        high = np.array([cells[(row, c)]["success_interval_95"][1] if np.isfinite(r) else np.nan
                         for c, r in zip(columns, rate)])
        axes.bar(x, np.nan_to_num(rate), width, label=row, color=f"C{k}")
        axes.errorbar(x, rate, yerr=[rate - low, high - rate], fmt="none", ecolor="black", capsize=2, linewidth=0.8)
    axes.set_xticks(np.arange(len(columns)), columns, fontsize=8)
    axes.set_ylim(0, 1.05)
    axes.set_ylabel("success rate")
    axes.set_title(payload["title"], fontsize=10)
    axes.legend(fontsize=7, ncol=min(len(rows), 3))
    axes.grid(axis="y", alpha=0.3)
    try:
        return save_figure_atomic(figure, path, dpi=100, bbox_inches="tight")
    finally:
        plt.close(figure)

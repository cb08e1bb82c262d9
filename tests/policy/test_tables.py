"""The paper's tables: methods as input ablations, cells keyed by their whole definition, shared
runs and snapshots, the cache, and the shipped table JSON checked against today's definitions
and the README."""

import json
import shlex
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import torch  # noqa: E402

from policy.cli import main  # noqa: E402
from policy.experiments import methods  # noqa: E402
from policy.experiments.cells import (LEARNING_CURVE_RECIPE, Cell, definition_hash, estimate_seconds,  # noqa: E402
                                      recipe_settings, run_cell, snapshot_steps)
from policy.experiments.tables import (TABLE_3_FRACTIONS, TABLES, _run_on_ray, all_cells,  # noqa: E402
                                       cheapest_first, groups, layout, readme_markers, render_markdown,
                                       report_layout, restore_cells, update_readme, write_table)
from policy.networks.vtp import VTPConfig, VTPNetwork  # noqa: E402
from policy.student.inputs import PROPRIO_DIM  # noqa: E402
from policy.student.student import StudentNetworkPolicy  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TINY_STUDENT = tuple(sorted(dict(points=160, buffer_size=100, batch_size=4, learning_starts=5, eval_every=10,
                                 eval_episodes=1, beta_decay_steps=10, hidden=(16,), components=2,
                                 threads=1).items()))
TINY_VTA = tuple(sorted(dict(label="hindsight", episodes=2, points=160, steps=2, batch_size=2, eval_every=1,
                             held_out=0.5, threads=1).items()))
TINY = dict(teacher="scripted", episodes=2, student=TINY_STUDENT, vta=TINY_VTA)


def test_the_methods_differ_only_in_what_the_points_carry():
    assert set(methods.METHODS) == {"tars", "rs", "va", "pn-mlp", "vision", "vision-affordance"}
    tars, rs, va, pn = (methods.get_method(name) for name in ("tars", "rs", "va", "pn-mlp"))
    assert (tars.affordance, tars.modality_flags, tars.touch) == (True, True, True)
    assert (rs.affordance, va.modality_flags, pn.affordance, pn.modality_flags) == (False, False, False, False)
    assert not methods.get_method("vision").touch
    with pytest.raises(ValueError, match="method"):
        methods.get_method("tars-v2")


def observation(touching: bool):
    rng = np.random.default_rng(1)
    features = np.zeros((8, 2), np.float32)
    features[:5, 0], features[5:7, 1] = 1, 1  # five camera points, two tactile, one empty slot
    wrench = np.zeros((2, 6))
    wrench[:, 2] = -5.0 if touching else 0.0
    cloud = rng.normal(size=(8, 3))
    if not touching:
        cloud[5:7] += 0.3
    return {"cloud": cloud, "cloud_features": features, "cloud_mask": np.array([1] * 7 + [0], np.int8),
            "proprio": rng.normal(size=21), "tactile_wrench": wrench}


def test_a_vision_only_student_cannot_feel_the_pads():
    torch.manual_seed(0)
    network = VTPNetwork(VTPConfig(proprio_dim=PROPRIO_DIM, hidden=(16,), components=2))
    vision = StudentNetworkPolicy(network, touch=False)
    np.testing.assert_array_equal(vision(observation(True)), vision(observation(False)))
    tactile = StudentNetworkPolicy(network)
    assert not np.allclose(tactile(observation(True)), tactile(observation(False)))
    blind = StudentNetworkPolicy(network, modality_flags=False)
    assert not np.allclose(blind(observation(True)), tactile(observation(True)))  # the flags reach the network


def test_a_cell_key_covers_its_whole_definition(tmp_path):
    cell = Cell("tars", "Lift", **TINY)
    assert cell.key() == Cell("tars", "Lift", **TINY).key()
    changed = [replace(cell, method="rs"), replace(cell, seed=1), replace(cell, steps=7), replace(cell, episodes=3),
               replace(cell, object_name="apple"), replace(cell, downsample=4),
               replace(cell, student=tuple(sorted({**dict(TINY_STUDENT), "learning_rate": 1e-3}.items()))),
               replace(cell, vta=tuple(sorted({**dict(TINY_VTA), "radius": 0.02}.items())))]
    assert len({cell.key()} | {c.key() for c in changed}) == len(changed) + 1
    # the teacher counts by its weights, not only its path, and not by the rest of its archive
    teacher = tmp_path / "teacher"
    teacher.mkdir()

    def save_teacher(weights: bytes, settings: bytes) -> str:
        with zipfile.ZipFile(teacher / "teacher.zip", "w") as archive:
            archive.writestr("data", settings)
            archive.writestr("policy.pth", weights)
        return replace(cell, teacher=str(teacher)).key()

    first = save_teacher(b"one", b"{}")
    assert save_teacher(b"two", b"{}") != first
    assert save_teacher(b"one", b'{"replay_buffer_kwargs": "demonstrations"}') == first
    (teacher / "teacher.zip").write_bytes(b"not an archive")
    with pytest.raises(ValueError, match="policy.pth"):
        replace(cell, teacher=str(teacher)).key()
    # training shares a run across evaluations and step counts, not across methods
    assert definition_hash(replace(cell, downsample=4, steps=7).training_definition()) == definition_hash(
        cell.training_definition())
    assert definition_hash(replace(cell, method="va").training_definition()) != definition_hash(
        cell.training_definition())


def test_a_new_world_version_makes_new_cells_and_vtas(monkeypatch):
    from policy import envs

    cell = Cell("tars", "Lift", **TINY)
    other_task = Cell("tars", "PullDrawer", **TINY)
    before = cell.key(), definition_hash(cell.vta_definition()), other_task.key()
    monkeypatch.setitem(envs.WORLD_VERSIONS, "Lift", 2)
    assert cell.definition()["world"] == 2 and cell.vta_definition()["world"] == 2
    assert cell.key() != before[0] and definition_hash(cell.vta_definition()) != before[1]
    assert other_task.key() == before[2]  # the other tasks' cells stay


def test_the_tables_lay_out_the_papers_cells():
    one = layout(1)
    assert len(one) == 20 and {e["column"] for e in one} == {"Lift", "PickPlace", "PullDrawer", "OpenDoor"}
    assert {e["row"] for e in one} == {"TARS", "RS", "VA", "PN+MLP", "TARS (DS)"}
    ds = [e for e in one if e["row"] == "TARS (DS)"][0]["cells"][0]
    assert ds.downsample == 4 and ds.training_definition() == Cell("tars", ds.task).training_definition()
    two = layout(2, seeds=2)
    assert len(two) == 21 and all(len(e["cells"]) == 2 for e in two)
    assert {c.object_name for c in all_cells(two)} == {None, "apple", "can", "bottle", "pear", "duck", "egg"}
    three = layout(3)
    tars = [e["cells"][0] for e in three if e["method"] == "tars"]
    assert [c.steps for c in tars] == [round(f * LEARNING_CURVE_RECIPE["steps"]) for f in TABLE_3_FRACTIONS]
    assert snapshot_steps(tars[-1], all_cells(three)) == [c.steps for c in tars]  # one run, four snapshots
    config = tars[-1].student_config()  # Table III's own recipe, the one that learns Pick and Place
    assert (config.auxiliary_weight, config.auxiliary_input, config.update_every, config.beta) == (1.0, True, 2, "tars")
    assert {c.student for c in all_cells(three)} == {recipe_settings(LEARNING_CURVE_RECIPE)}
    table_1_tars = next(e["cells"][0] for e in one if e["method"] == "tars" and e["column"] == "PickPlace")
    assert table_1_tars.student_config().auxiliary_weight == 0.0  # Table I keeps the cell recipe: its own run
    assert definition_hash(table_1_tars.training_definition()) != definition_hash(tars[0].training_definition())
    assert layout(3, steps=8, **TINY)[0]["cells"][0].student == TINY_STUDENT  # a given recipe still wins
    with pytest.raises(ValueError, match="table"):
        layout(4)
    with pytest.raises(ValueError, match="seeds"):
        layout(1, seeds=0)


def test_cells_train_once_share_their_student_and_are_cached(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # where the commands a cell records run from
    short = Cell("tars", "Lift", steps=10, **TINY)
    long_ds = Cell("tars", "Lift", steps=20, downsample=4, **TINY)
    cells = [short, long_ds]
    before = estimate_seconds(cells, tmp_path)
    assert before[0] > before[1] > 0  # the VTA is counted once, on the first cell
    first = run_cell(short, tmp_path, cells, progress=False)
    assert first["episodes"] == 2 and 0 <= first["successes"] <= 2 and first["key"] == short.key()
    assert first["training"]["student_steps"] == 10 and "--vta" in first["training"]["command"]
    # The environment that trained and evaluated the cell is on its record.
    assert first["training"]["libraries"]["mujoco"] == first["evaluation_libraries"]["mujoco"] == mujoco.__version__
    assert first["evaluation_libraries"]["torch"] == torch.__version__
    low, high = first["success_interval_95"]
    assert low <= first["success_rate"] <= high
    assert main(shlex.split(first["evaluation_command"])[1:]) == 0  # the command recorded gives the result
    again = json.loads((tmp_path / "out" / "evaluations" / "Lift" / "evaluation.json").read_text())
    assert (again["successes"], again["mean_length"]) == (first["successes"], first["mean_length"])
    second = run_cell(long_ds, tmp_path, cells, progress=False)
    assert second["training"]["student_steps"] == 20  # resumed the shared run from 10 steps
    runs = list((tmp_path / "students").iterdir())
    assert len(runs) == 1 and sorted(p.name for p in (runs[0] / "snapshots").iterdir()) == ["10", "20"]
    assert len(list((tmp_path / "vta").iterdir())) == 1
    stamp = (tmp_path / "cells" / f"{short.key()}.json").stat().st_mtime_ns
    assert run_cell(short, tmp_path, cells, progress=False) == first  # cached, not rerun
    assert (tmp_path / "cells" / f"{short.key()}.json").stat().st_mtime_ns == stamp
    assert estimate_seconds(cells, tmp_path) == [0.0, 0.0]
    # Queued cheapest first: the finished run's group (nothing left) before a fresh one.
    fresh = Cell("rs", "Lift", steps=10, **TINY)
    assert cheapest_first(groups([fresh, short, long_ds]), tmp_path) == [[short, long_ds], [fresh]]


def first_entry(entries: list[dict], method: str) -> int:
    """Index of ``method``'s first entry (Table III: its 25% column)."""
    return next(i for i, entry in enumerate(entries) if entry["method"] == method)


def test_a_fresh_cache_resumes_from_the_cells_the_json_records(tmp_path):
    entries = layout(3, steps=8, **TINY)
    vision = first_entry(entries, "vision")
    cell = entries[vision]["cells"][0]  # vision only at 25%: 2 steps, no VTA
    first = run_cell(cell, tmp_path / "old", all_cells(entries), progress=False)
    write_table(3, entries, tmp_path / "old", tmp_path / "results")
    fresh = tmp_path / "fresh"
    assert restore_cells(3, fresh, tmp_path / "results", steps=8, log=lambda _: None, **TINY) == 1
    assert json.loads((fresh / "cells" / f"{cell.key()}.json").read_text()) == first
    again = write_table(3, entries, fresh, tmp_path / "results")  # the JSON keeps the cell
    assert again["entries"][vision]["finished"] and again["entries"][vision]["successes"] == first["successes"]
    assert restore_cells(3, fresh, tmp_path / "results", steps=8, log=lambda _: None, **TINY) == 0  # nothing twice
    # Tables share cells: under one recipe (here the tiny one) RS at 100% of Table III is Table
    # I's RS on PickPlace, so Table I takes it back from table3.json alone.
    rs = next(e for e in entries if e["method"] == "rs" and e["column"] == "100%")["cells"][0]
    assert rs.key() in {c.key() for c in all_cells(layout(1, steps=8, **TINY))}
    run_cell(rs, tmp_path / "old", all_cells(entries), progress=False)
    write_table(3, entries, tmp_path / "old", tmp_path / "results")
    assert restore_cells(1, tmp_path / "first", tmp_path / "results", steps=8, log=lambda _: None, **TINY) == 1
    assert (tmp_path / "first" / "cells" / f"{rs.key()}.json").is_file()
    # A record of another recipe (here: other step counts) is stale and stays out.
    assert restore_cells(3, tmp_path / "other", tmp_path / "results", steps=40, log=lambda _: None, **TINY) == 0
    # A record whose definition no longer hashes to its key was edited: refused, loudly.
    payload = json.loads((tmp_path / "results" / "table3.json").read_text())
    payload["entries"][vision]["cells"][0]["definition"]["steps"] = 3
    (tmp_path / "results" / "table3.json").write_text(json.dumps(payload))
    with pytest.raises(ValueError, match="edited"):
        restore_cells(3, tmp_path / "edited", tmp_path / "results", steps=8, log=lambda _: None, **TINY)
    # A record without its result, or a file that is not a table JSON, is named, not half-restored.
    del payload["entries"][vision]["cells"][0]["successes"]
    (tmp_path / "results" / "table3.json").write_text(json.dumps(payload))
    with pytest.raises(ValueError, match="table3.json.*lacks successes"):
        restore_cells(3, tmp_path / "partial", tmp_path / "results", steps=8, log=lambda _: None, **TINY)
    assert not (tmp_path / "partial" / "cells").exists()
    (tmp_path / "results" / "table3.json").write_text("{")
    with pytest.raises(ValueError, match="table3.json: not a table JSON"):
        restore_cells(3, tmp_path / "broken", tmp_path / "results", steps=8, log=lambda _: None, **TINY)


def test_on_ray_the_cells_match_an_in_process_run(tmp_path):
    """Two groups, one needing a VTA (its task waits for the VTA's) and one not: the workers
    train and evaluate exactly what one process does, seed for seed."""
    ray = pytest.importorskip("ray")
    entries = layout(3, steps=8, **TINY)
    cells = all_cells(entries)
    chosen = [entries[first_entry(entries, method)]["cells"][0] for method in ("vision-affordance", "rs")]
    local = [run_cell(cell, tmp_path / "local", cells, progress=False) for cell in chosen]
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        _run_on_ray(chosen, cells, tmp_path / "ray", "local", write=lambda: None)
    finally:
        ray.shutdown()
    assert len(list((tmp_path / "ray" / "vta").iterdir())) == 1
    for cell, here in zip(chosen, local):
        there = json.loads((tmp_path / "ray" / "cells" / f"{cell.key()}.json").read_text())
        assert (there["successes"], there["mean_length"]) == (here["successes"], here["mean_length"])
        weights = [torch.load(Path(root) / "students" / definition_hash(cell.training_definition()) / "snapshots"
                              / str(cell.steps) / "student.pt", weights_only=True)
                   for root in (tmp_path / "local", tmp_path / "ray")]
        assert weights[0].keys() == weights[1].keys()
        for name in weights[0]:
            torch.testing.assert_close(weights[0][name], weights[1][name], rtol=0, atol=0)


def test_an_entry_pools_every_finished_seed_whatever_seeds_a_run_asks(tmp_path):
    two = layout(3, seeds=2, steps=8, **TINY)
    index = first_entry(two, "vision")
    vision = two[index]["cells"]  # vision only at 25%: 2 steps, no VTA, seeds 0 and 1
    rows = [run_cell(cell, tmp_path / "runs", all_cells(two), progress=False) for cell in vision]
    assert [row["cell"]["seed"] for row in rows] == [0, 1]
    payload = write_table(3, report_layout(3, steps=8, **TINY), tmp_path / "runs", tmp_path / "results")
    entry = payload["entries"][index]
    assert entry["finished"] and entry["keys"] == [cell.key() for cell in vision] and entry["seeds"] == [0, 1]
    assert entry["episodes"] == 4 and entry["successes"] == sum(row["successes"] for row in rows)
    assert not payload["entries"][index + 1]["finished"] and payload["entries"][index + 1]["keys"] == []
    assert ", n=4, 2 seeds) |" in render_markdown(payload).splitlines()[2 + index // 4]
    # A fresh cache takes both seeds back from the JSON, though a plain run trains one.
    assert restore_cells(3, tmp_path / "fresh", tmp_path / "results", steps=8, log=lambda _: None, **TINY) == 2
    again = write_table(3, report_layout(3, steps=8, **TINY), tmp_path / "fresh", tmp_path / "results")
    assert again["entries"][index]["successes"] == entry["successes"] and again["entries"][index]["episodes"] == 4
    # One seed alone reads as before, without a seed count.
    one = write_table(3, layout(3, steps=8, **TINY), tmp_path / "fresh", tmp_path / "other")
    assert one["entries"][index]["episodes"] == 2 and ", n=2) |" in render_markdown(one).splitlines()[2 + index // 4]


def test_markdown_comes_from_the_json_and_replaces_only_its_section(tmp_path):
    entries = layout(3, **TINY)
    payload = write_table(3, entries, tmp_path / "runs", tmp_path / "results")
    assert (tmp_path / "results" / "table3.png").is_file()
    assert not any(e["finished"] for e in payload["entries"])
    payload["entries"][0].update(finished=True, success_rate=0.5, success_interval_95=[0.3, 0.7], episodes=20)
    text = render_markdown(payload)
    assert text.splitlines()[2].startswith(f"| {payload['rows'][0]} | 50% (30-70, n=20) | - |")
    readme = tmp_path / "README.md"
    start, end = readme_markers(3)
    readme.write_text(f"intro\n{start}\nold table\n{end}\nrest\n")
    assert update_readme(readme, payload)
    assert readme.read_text() == f"intro\n{start}\n{text}{end}\nrest\n"
    assert not update_readme(readme, {**payload, "table": 1})


@pytest.mark.parametrize("table", TABLES)
def test_shipped_tables_match_todays_definitions_and_the_readme(table):
    path = ROOT / "data" / "results" / f"table{table}.json"
    if not path.is_file():
        pytest.skip(f"table {table} has no results yet")
    payload = json.loads(path.read_text())
    current = {(e["row"], e["column"]): [c.key() for c in e["cells"]] for e in report_layout(table)}
    for entry in payload["entries"]:
        assert set(entry["keys"]) <= set(current[(entry["row"], entry["column"])]), (entry["row"], entry["column"])
        assert entry["keys"] == [cell["key"] for cell in entry.get("cells", [])]
        for cell in entry.get("cells", []):
            assert definition_hash(cell["definition"]) == cell["key"]  # nothing edited by hand
    start, end = readme_markers(table)
    readme = (ROOT / "README.md").read_text()
    assert f"{start}\n{render_markdown(payload)}{end}" in readme

"""One table cell: train (or reuse) a method's student, evaluate it, cache the result by hash.

A cell is a method (`policy.experiments.methods`) on a task with a training seed, a DAgger
budget and an evaluation (episodes on seeds 0, 1, ..., optionally another object or the DS
test). Its work splits into runs that other cells share:

- the task's VTA (`policy.learn.vta.train_vta`, hindsight label), keyed by task, teacher and
  VTA settings: every affordance method on a task uses the same one;
- the student (`policy.learn.dagger.train_student`), keyed by everything that shapes its
  training but its step count: Table III's points of training are snapshots of one run
  (``snapshots/<steps>/``), and TARS's DS test and Table II's objects evaluate the same student.

Every run resumes where it stopped (the trainers' own checkpoints), and a finished cell is a
``cells/<hash>.json`` that is never recomputed; the hash covers the whole definition (method,
settings, teacher weights, evaluation), so changing any of them makes a new cell rather than
reusing a stale one. A cell records the library versions that trained its student (from the
snapshot's ``training.json``) and those that evaluated it (`tactile.commands.library_versions`):
they are not in the hash, but they tell two runs of one definition apart (two Table III rows
rerun in a rebuilt environment differed from their first runs, and no versions were on record
to say why).

Folder (``root``, default ``out/tables``)::

    vta/<hash>/               a VTA run
    students/<hash>/          a student run; snapshots/<steps>/ its student at each cell's budget
    cells/<hash>.json         finished cells
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from policy.experiments.methods import get_method
from policy.learn.resume import teacher_weights, weights_digest
from tactile.commands import library_versions
from tactile.files import atomic_directory, portable_path, write_json_atomic

CELL_FORMAT = 1
STUDENT_RECIPE = {"steps": 6_000, "beta_decay_steps": 3_000, "batch_size": 32, "eval_every": 1_500,
                  "eval_episodes": 20, "threads": 1}  # the 30-minute cell budget (README)
# Table III's: the standalone recipe that first learnt Pick and Place (estimate the object and
# the goal, then act on the estimate; 45/100 at 40,000 steps, docs/students.md), so that its
# points of training can rank the methods, which the cell recipe cannot (every method 0-5%).
LEARNING_CURVE_RECIPE = {"steps": 40_000, "beta": "tars", "update_every": 2, "buffer_size": 48_000,
                         "batch_size": 32, "auxiliary_weight": 1.0, "auxiliary_input": True,
                         "eval_every": 5_000, "eval_episodes": 20, "threads": 1}
VTA_RECIPE = {"label": "hindsight", "steps": 1_500, "threads": 1}  # as the shipped VTAs
# Measured on this 2-core machine with one other job running (README), for the estimate only:
# the cell recipe's 0.28 s per DAgger step (one update per step) and the 40,000-step PickPlace
# run's 0.154 s (one per two steps) split into collection and a batch-32 update.
SECONDS_PER_COLLECTION_STEP = 0.03
SECONDS_PER_UPDATE = 0.25
SECONDS_PER_VTA = 600.0
SECONDS_PER_EVALUATION_STEP = 0.012


def recipe_settings(recipe: dict) -> tuple:
    """A recipe's `StudentConfig` settings but its step count, as `Cell.student` holds them."""
    return tuple(sorted((k, v) for k, v in recipe.items() if k != "steps"))


@dataclass(frozen=True)
class Cell:
    """One table cell.

    Attributes:
        method: a `policy.experiments.methods.METHODS` key.
        task: a TARS task.
        seed: the student's training seed.
        steps: DAgger steps of its training (Table III: fractions of the budget).
        episodes: evaluation episodes, on seeds 0 .. episodes - 1.
        object_name: evaluate on this object instead of the training one (Table II).
        downsample: evaluate on this many times fewer points (the DS test).
        teacher: the teacher folder ("" : the shipped ``data/policies/<task>/teacher``).
        student: settings of `policy.learn.dagger.StudentConfig` besides the method's (the recipe).
        vta: settings of `policy.learn.vta.VTAConfig`.
    """

    method: str
    task: str
    seed: int = 0
    steps: int = STUDENT_RECIPE["steps"]
    episodes: int = 100
    object_name: str | None = None
    downsample: int = 1
    teacher: str = ""
    student: tuple = recipe_settings(STUDENT_RECIPE)
    vta: tuple = tuple(sorted(VTA_RECIPE.items()))

    def __post_init__(self):
        from policy.envs import TASKS

        get_method(self.method)
        if self.task not in TASKS:
            raise ValueError(f"task: expected one of {sorted(TASKS)}, got {self.task!r}")

    @property
    def teacher_path(self) -> str:
        if self.teacher:
            return self.teacher
        from tactile.commands import shipped_data_dir

        return str(shipped_data_dir() / "policies" / self.task / "teacher")

    def student_config(self):
        """The `StudentConfig` of this cell's training run."""
        from policy.learn.dagger import StudentConfig

        method = get_method(self.method)
        return StudentConfig(**dict(self.student), steps=self.steps, seed=self.seed,
                             modality_flags=method.modality_flags, touch=method.touch)

    def vta_config(self):
        """The `VTAConfig` of this cell's affordance network; None for a method without one."""
        from policy.learn.vta import VTAConfig

        return VTAConfig(**dict(self.vta)) if get_method(self.method).affordance else None

    def vta_definition(self) -> dict | None:
        config = self.vta_config()
        if config is None:
            return None
        return {"task": self.task, **world_entry(self.task), "teacher": teacher_identity(self.teacher_path),
                "config": asdict(config)}

    def training_definition(self) -> dict:
        """What shapes the student run, its step count aside (Table III snapshots share a run)."""
        config = self.student_config().definition()
        config.pop("steps")
        return {"format": CELL_FORMAT, "method": get_method(self.method).to_dict(), "task": self.task,
                **world_entry(self.task), "teacher": teacher_identity(self.teacher_path), "vta": self.vta_definition(),
                "student": config}

    def definition(self) -> dict:
        """Everything the cell's result depends on (what its hash covers)."""
        return {**self.training_definition(), "steps": self.steps,
                "evaluation": {"episodes": self.episodes, "seed": 0, "deterministic": True,
                               "object_name": self.object_name, "downsample": self.downsample}}

    def key(self) -> str:
        return definition_hash(self.definition())

    def describe(self) -> str:
        extra = [f"seed {self.seed}", f"{self.steps} steps"]
        if self.object_name:
            extra.append(self.object_name)
        if self.downsample != 1:
            extra.append(f"DS {self.downsample}x")
        return f"{get_method(self.method).label} on {self.task} ({', '.join(extra)})"


def definition_hash(definition: dict) -> str:
    """16 hex digits of the SHA-256 of ``definition`` as canonical JSON."""
    text = json.dumps(definition, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def missing_teacher(cell: Cell) -> str | None:
    """Why ``cell`` cannot run for want of a teacher, or None."""
    weights = teacher_weights(cell.teacher_path)
    if weights is None or weights.is_file():
        return None
    return f"no teacher weights at {portable_path(weights)}; train one with `tars train teacher --task {cell.task}`"


def teacher_identity(path: str) -> dict:
    """The teacher by its portable path and the SHA-256 of its network weights
    (`policy.learn.resume.weights_digest`: a retrained teacher is a different teacher, the same
    weights saved again are not; None while there is none), or ``{"path": "scripted"}``."""
    weights = teacher_weights(path)
    if weights is None:
        return {"path": "scripted"}
    return {"path": _source_relative(path), "weights_sha256": weights_digest(weights) if weights.is_file() else None}


def _source_relative(path) -> str:
    """``path`` relative to the source tree when inside it (a key must not depend on the
    working directory), else `portable_path`."""
    from tactile.commands import shipped_data_dir

    try:
        return str(Path(path).resolve().relative_to(shipped_data_dir().parent))
    except ValueError:
        return portable_path(path)


def world_entry(task: str) -> dict:
    """``{"world": version}`` of ``task``'s world (`policy.envs.WORLD_VERSIONS`) for a definition;
    empty at version 1, the world of the first cells, so that their keys stay."""
    from policy.envs import WORLD_VERSIONS

    version = WORLD_VERSIONS[task]
    return {} if version == 1 else {"world": version}


def snapshot_steps(cell: Cell, cells) -> list[int]:
    """The step counts at which ``cell``'s student run keeps a snapshot: those of every cell in
    ``cells`` that shares its run."""
    training = definition_hash(cell.training_definition())
    return sorted({c.steps for c in cells if definition_hash(c.training_definition()) == training} | {cell.steps})


def finished(cell: Cell, root) -> bool:
    return (Path(root) / "cells" / f"{cell.key()}.json").is_file()


def estimate_seconds(cells, root) -> list[float]:
    """Rough wall time still needed for each of ``cells`` (0 when finished), from the measured
    rates; work that cells share (a VTA, a student run) is counted on the first that needs it."""
    from policy.envs import TASKS

    root = Path(root)
    trained, vtas, estimates = {}, set(), []
    for cell in cells:
        if finished(cell, root):
            estimates.append(0.0)
            continue
        seconds = cell.episodes * TASKS[cell.task][1] * SECONDS_PER_EVALUATION_STEP
        training = definition_hash(cell.training_definition())
        folder = root / "students" / training
        if not (folder / "snapshots" / str(cell.steps)).is_dir():
            done = max(trained.get(training, 0), _student_steps(folder))
            update_every = dict(cell.student).get("update_every", 1)
            seconds += max(0, cell.steps - done) * (SECONDS_PER_COLLECTION_STEP + SECONDS_PER_UPDATE / update_every)
            trained[training] = max(done, cell.steps)
        vta = cell.vta_definition()
        if vta is not None and definition_hash(vta) not in vtas:
            vtas.add(definition_hash(vta))
            if not (root / "vta" / definition_hash(vta) / "vta.pt").is_file():
                seconds += SECONDS_PER_VTA
        estimates.append(seconds)
    return estimates


def _student_steps(folder: Path) -> int:
    try:
        return int(json.loads((folder / "progress.json").read_text())["steps"])
    except (OSError, ValueError, KeyError):
        return 0


def run_cell(cell: Cell, root, all_cells=(), ray_address: str | None = None, progress: bool = True) -> dict:
    """Finish ``cell`` in ``root`` (train what is missing, evaluate) and return its result;
    a cell already finished is read back. ``all_cells``: the cells whose step counts the shared
    student run keeps snapshots for (`snapshot_steps`)."""
    root = Path(root)
    result_path = root / "cells" / f"{cell.key()}.json"
    if result_path.is_file():
        return json.loads(result_path.read_text())
    started = time.perf_counter()
    vta_folder, vta_seconds = cell_vta(cell, root, progress)
    student, student_info = _student(cell, root, vta_folder, snapshot_steps(cell, all_cells), progress)
    result = _evaluate(cell, student, ray_address, progress)
    result.update(key=cell.key(), definition=cell.definition(), cell=_cell_fields(cell),
                  training={**student_info, "vta_wall_s": vta_seconds, "vta": portable_path(vta_folder) if vta_folder else None},
                  wall_s=round(time.perf_counter() - started, 1))
    write_json_atomic(result_path, result)
    return json.loads(result_path.read_text())  # as a cached cell reads back (tuples as lists)


def _cell_fields(cell: Cell) -> dict:
    fields = asdict(cell)
    fields["student"], fields["vta"] = dict(cell.student), dict(cell.vta)
    return fields


def cell_vta(cell: Cell, root: Path, progress: bool) -> tuple[Path | None, float]:
    """The cell's VTA folder, trained (or resumed) when missing, and its training's wall time."""
    from policy.learn.vta import train_vta

    definition = cell.vta_definition()
    if definition is None:
        return None, 0.0
    folder = root / "vta" / definition_hash(definition)
    info_file = folder / "config.json"
    if not (folder / "vta.pt").is_file() or not info_file.is_file():
        config = cell.vta_config()
        command = f"tars train vta --task {cell.task} --teacher {portable_path(cell.teacher_path)} " + " ".join(
            f"--{k.replace('_', '-')} {v}" for k, v in sorted(dict(cell.vta).items())) + f" --out {portable_path(folder)}"
        start = time.perf_counter()
        train_vta(cell.task, config, folder, cell.teacher_path, resume=(folder / "checkpoint.pt").exists(),
                  command=command, progress=progress)
        write_json_atomic(folder / "timing.json", {"wall_s": round(time.perf_counter() - start, 1)})
    try:
        seconds = float(json.loads((folder / "timing.json").read_text())["wall_s"])
    except (OSError, ValueError, KeyError):
        seconds = float(json.loads(info_file.read_text()).get("wall_s", 0.0))
    return folder, seconds


def _student(cell: Cell, root: Path, vta_folder: Path | None, snapshots: list[int], progress: bool):
    """The cell's student snapshot folder (training the shared run up to it, keeping every
    snapshot on the way) and its training record."""
    from policy.learn.dagger import train_student

    folder = root / "students" / definition_hash(cell.training_definition())
    snapshot = folder / "snapshots" / str(cell.steps)
    base = cell.student_config()
    for steps in snapshots:
        if (folder / "snapshots" / str(steps)).is_dir():
            continue
        done = _student_steps(folder)
        if done > steps:
            raise ValueError(f"cell: the shared student run in {str(folder)!r} is at {done} steps, past the "
                             f"{steps}-step snapshot it lacks; delete that folder to retrain it")
        config = replace(base, steps=steps)
        command = _student_command(cell, config, vta_folder, folder / "run")
        state = train_student(cell.task, config, folder / "run", cell.teacher_path,
                              None if vta_folder is None else str(vta_folder),
                              resume=(folder / "run" / "checkpoint" / "state.pt").exists(), command=command,
                              progress=progress)
        _snapshot(folder / "run", folder / "snapshots" / str(steps),
                  {"steps": state["steps"], "wall_s": round(state["wall_s"], 1), "best": state["best"],
                   "command": command, "libraries": library_versions()})
        write_json_atomic(folder / "progress.json", {"steps": state["steps"]})
        if steps >= cell.steps:
            break
    info = json.loads((snapshot / "training.json").read_text())
    return snapshot, {"student_steps": info["steps"], "student_wall_s": info["wall_s"], "command": info["command"],
                      "student": portable_path(snapshot), "libraries": info.get("libraries")}  # None: an older snapshot


def _student_command(cell: Cell, config, vta_folder: Path | None, out: Path) -> str:
    from policy.learn.dagger import StudentConfig

    default = asdict(StudentConfig())
    flags = []
    for name, value in asdict(config).items():
        if value == default[name]:
            continue
        option = "--" + name.replace("_", "-")
        flags.append(option if value is True else f"--no-{name.replace('_', '-')}" if value is False
                     else f"{option} {value}")
    vta = f" --vta {portable_path(vta_folder)}" if vta_folder else ""
    return (f"tars train student --task {cell.task} --teacher {portable_path(cell.teacher_path)}{vta} "
            f"{' '.join(flags)} --out {portable_path(out)}").replace("  ", " ")


def _snapshot(run: Path, snapshot: Path, record: dict) -> None:
    """The run's current best student (student.pt, config.json, reference.json, vta/) and
    ``record`` (training.json) into the folder ``snapshot``, whole or not at all."""
    with atomic_directory(snapshot) as temporary:
        write_json_atomic(Path(temporary) / "training.json", record)
        for name in ("student.pt", "config.json", "reference.json", "training.csv"):
            if (run / name).is_file():
                shutil.copyfile(run / name, Path(temporary) / name)
        if (run / "vta").is_dir():
            shutil.copytree(run / "vta", Path(temporary) / "vta")


def _evaluate(cell: Cell, student: Path, ray_address: str | None, progress: bool) -> dict:
    from policy.evaluation import evaluate
    from policy.rollout.episodes import PolicySpec

    spec = PolicySpec(str(student), downsample=cell.downsample, object_name=cell.object_name)
    summary, _ = evaluate(cell.task, spec, cell.episodes, 0, ray_address=ray_address, progress=progress)
    command = f"tars evaluate policy --task {cell.task} --policy {portable_path(student)} --episodes {cell.episodes} --seed 0"
    if cell.downsample != 1:
        command += f" --downsample {cell.downsample}"
    if cell.object_name:
        command += f" --object {cell.object_name}"
    return {"successes": summary["successes"], "episodes": summary["episodes"], "success_rate": summary["success_rate"],
            "success_interval_95": summary["success_interval_95"], "mean_length": summary["mean_length"],
            "evaluation_command": command, "evaluation_libraries": library_versions()}

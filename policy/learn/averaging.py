"""Averaging the weights of students fine-tuned from one another (a weight average, or "model
soup", of Wortsman et al. 2022): one student whose every weight is the weighted mean of that
weight across the given students.

Weights average meaningfully only between networks in one basin, such as a student and the
`policy.learn.consistency` rounds fine-tuned from it; so every student must have the same
network, cloud, ablations and VTA (the affordance network's bytes), and the weights that differ
must be floating point. Integer buffers must agree. The average is taken in float64 and stored in
each tensor's own dtype.

Output folder, a student folder as `policy.learn.dagger` writes one (`StudentPolicy` loads it)::

    student.pt, config.json, vta/   the averaged student (config.json: the first student's, its
                                    training kept under ``earlier_stages``, the average's
                                    students, their digests and weights under ``average``)
    reference.json                  a stored observation's network inputs and the student's action on them
"""

from __future__ import annotations

import json
from pathlib import Path

from tactile.files import portable_path, write_json_atomic, write_torch_atomic


def average_students(students, out, weights=None, command: str = "") -> dict:
    """Write the weighted average of the student folders ``students`` (at least two) to ``out``;
    ``weights``: one positive number per student (normalised to sum 1; None: equal). Returns the
    ``average`` record written into ``config.json``.

    Raises:
        ValueError: fewer than two students, a folder that is no student, students whose network,
            cloud, ablations or VTA differ, integer buffers that differ, a bad weight list, or an
            ``out`` that already holds a student.
    """
    import torch

    from policy.learn.dagger import StudentConfig, copy_vta, write_reference
    from policy.student.student import check_same_inputs, fold_stage, load_student, student_digest

    paths = [Path(path) for path in students]
    if len(paths) < 2:
        raise ValueError(f"students: expected at least two student folders to average, got {len(paths)}")
    if weights is None:
        weights = [1.0] * len(paths)
    weights = [float(w) for w in weights]
    if len(weights) != len(paths) or not all(w > 0 for w in weights):
        raise ValueError(f"weights: expected {len(paths)} positive numbers, one per student, got {weights}")
    out = Path(out)
    if (out / "student.pt").exists():
        raise ValueError(f"out: {str(out)!r} already holds a student; choose another folder")
    loaded = [load_student(path, "students") for path in paths]
    for path, student in zip(paths[1:], loaded[1:]):
        check_same_inputs(loaded[0], student, paths[0], path, "students", "the first student")
    shares = [w / sum(weights) for w in weights]
    states = [student.network.state_dict() for student in loaded]
    averaged = {}
    for key, first in states[0].items():
        values = [state[key] for state in states]
        if all(torch.equal(first, value) for value in values[1:]):
            averaged[key] = first
        elif first.is_floating_point():
            averaged[key] = sum(share * value.double() for share, value in zip(shares, values)).to(first.dtype)
        else:
            raise ValueError(f"students: their {key!r} (not floating point) differ; only weights can be averaged")
    network = loaded[0].network
    network.load_state_dict(averaged)
    info = json.loads((paths[0] / "config.json").read_text())
    earlier = fold_stage(info)
    record = {"students": [portable_path(path) for path in paths],
              "digests": [student_digest(path) for path in paths], "shares": shares}
    info.update({"init": portable_path(paths[0]), "aggregate": [], "command": command, "resumed_with": [],
                 "best": None, "earlier_stages": earlier, "average": record})
    out.mkdir(parents=True, exist_ok=True)
    write_torch_atomic(out / "student.pt", network.state_dict())
    if info.get("vta"):
        copy_vta(paths[0] / "vta", out)
    write_json_atomic(out / "config.json", info)
    write_reference(out, info["task"], StudentConfig.from_dict(info["config"]), network, loaded[0].vta)
    return record

"""The README's Python examples run (examples are tests)."""

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[2] / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_fem_example_runs_and_recovers_a_press():
    from fem import BubbleModel, elliptic_dome
    from fem.synthetic import gaussian_press_forces

    block = next(b for b in python_blocks() if "from fem import BubbleModel" in b)
    vertices, triangles, rim = elliptic_dome(390)
    model = BubbleModel(vertices, triangles, rim)
    forces = gaussian_press_forces(model, vertices[np.argmax(vertices[:, 2])], 5000.0, 0.01)
    namespace = {"displacements": model.displacements_under(forces, 100.0), "delta_p": 100.0}
    namespace["next_displacements"], namespace["next_dp"] = namespace["displacements"], 100.0
    namespace["triangle_ids"], namespace["barycentric"] = np.array([0]), np.array([[1.0, 0.0, 0.0]])
    exec(block, namespace)
    assert np.linalg.norm(namespace["est"].net_force - forces.sum(axis=0)) < 0.1 * np.linalg.norm(forces.sum(axis=0))


def test_manipulation_example_runs():
    block = next(b for b in python_blocks() if "gym.make" in b)
    namespace = {}
    exec(block, namespace)
    assert "is_success" in namespace["info"]


def test_bubble_example_reads_a_real_frame():
    import os

    import pytest

    dataset = os.environ.get("TARS_PUNYO_PRESS")
    if not dataset or not Path(dataset, "frames.csv").exists():
        pytest.skip("TARS_PUNYO_PRESS does not point at the punyo-press dataset")
    from tactile.bubble import load_sensor, open_recording

    block = next(b for b in python_blocks() if "BubbleSensor.from_recording" in b)
    recording = open_recording(dataset)
    description = load_sensor(Path(__file__).resolve().parents[2] / "data/sensors/punyo-press.json")
    row = int(np.flatnonzero(recording.frames == 80)[0])  # mid-press
    pressure = description.pressure_pa(recording.column(description.pressure_column))[row]
    namespace = {"path": dataset, "color_bgr": recording.color(80),
                 "depth_m": recording.depth(80, description.depth_unit_m),
                 "pressure_pa": float(pressure), "timestamp": float(recording.times[row])}
    cwd = os.getcwd()
    os.chdir(Path(__file__).resolve().parents[2])
    try:
        exec(block, namespace)
    finally:
        os.chdir(cwd)
    reading = namespace["reading"]
    assert reading.sensor == "bubble" and reading.in_contact
    assert np.linalg.norm(reading.force) > 0.5  # the press peaks near 3.5 N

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

"""Importing the core packages loads no heavy dependency (DESIGN.md: fem and calibration stay light)."""

import subprocess
import sys

import pytest

HEAVY = ("torch", "mujoco", "open3d", "cv2", "gymnasium")


@pytest.mark.parametrize("module", ["fem", "tactile", "calibration", "calibration.bubble",
                                    "calibration.gelsight_adjustment", "policy", "policy.cli"])
def test_import_loads_nothing_heavy(module):
    code = f"import sys, {module}; print(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", f"importing {module} loaded {out.strip()}"


ORDER = ["fem", "tactile", "calibration", "policy"]  # an import may only point down this list


def test_imports_point_down_the_package_order():
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    violations = []
    for level, package in enumerate(ORDER):
        for path in (root / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                    [node.module] if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 else [])
                for name in names:
                    top = name.split(".")[0]
                    if top in ORDER and ORDER.index(top) > level:
                        violations.append(f"{path.relative_to(root)} imports {name}")
    assert not violations, violations

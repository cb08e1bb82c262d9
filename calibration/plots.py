"""Pictures of bubble estimates: force against time, pressure maps. Written atomically as PNG."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

AXES = ("x", "y", "z")


def _save(figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".png")
    os.close(handle)
    try:
        figure.savefig(temporary, dpi=110)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


def force_vs_time(table, path, title: str = "") -> Path:
    """PNG of the estimated net force (mesh frame, N) against time, with the truth when known."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    force = table.wrench[:, :3]
    for k in range(3):
        axes[k].plot(table.t_s, force[:, k], label="estimate")
        if table.truth is not None:
            axes[k].plot(table.t_s, table.truth[:, k], "--", label="ground truth")
        axes[k].set_ylabel(f"F{AXES[k]} (N)")
    axes[3].plot(table.t_s, np.linalg.norm(force, axis=1), label="estimate")
    if table.truth is not None:
        axes[3].plot(table.t_s, np.linalg.norm(table.truth, axis=1), "--", label="ground truth")
    axes[3].set_ylabel("|F| (N)")
    axes[3].set_xlabel("t (s)")
    axes[0].legend(loc="upper left")
    axes[0].set_title(title or "net contact force, sensor mesh frame")
    figure.tight_layout()
    try:
        return _save(figure, Path(path))
    finally:
        plt.close(figure)


def pressure_map(table, row: int, path) -> Path:
    """PNG of the normal contact pressure (kPa) over the membrane, seen from above the dome."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(6, 4.5))
    v = table.vertices
    shading = axis.tripcolor(v[:, 0] * 1e3, v[:, 1] * 1e3, table.triangles, table.normal_pressure[row] / 1e3,
                             shading="gouraud", cmap="viridis")
    axis.triplot(v[:, 0] * 1e3, v[:, 1] * 1e3, table.triangles, color="w", lw=0.2, alpha=0.4)
    figure.colorbar(shading, ax=axis, label="normal pressure (kPa)")
    force = table.wrench[row, :3]
    axis.set_title(f"frame {int(table.frames[row])}, t = {table.t_s[row]:.2f} s, |F| = {np.linalg.norm(force):.2f} N")
    axis.set_xlabel("x (mm)")
    axis.set_ylabel("y (mm)")
    axis.set_aspect("equal")
    figure.tight_layout()
    try:
        return _save(figure, Path(path))
    finally:
        plt.close(figure)

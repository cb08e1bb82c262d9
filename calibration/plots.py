"""Pictures of bubble estimates: force against time, pressure maps. Written atomically as PNG."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tactile.plots import plot_pressure_field, save_figure_atomically

AXES = ("x", "y", "z")


def force_vs_time(table, path, title: str = "") -> Path:
    """PNG of the estimated net force (mesh frame, N) against time, with the truth when known;
    invalid frames (no estimate) leave gaps in the estimate's lines and are marked by red ticks
    along the bottom of each panel."""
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
    invalid = ~np.asarray(table.valid, dtype=bool)
    if invalid.any():
        for k, axis in enumerate(axes):
            label = f"invalid frame ({invalid.sum()})" if k == 0 else None
            axis.plot(table.t_s[invalid], np.zeros(invalid.sum()), "|", color="red", markersize=10,
                      transform=axis.get_xaxis_transform(), label=label)
    axes[0].legend(loc="upper left")
    axes[0].set_title(title or "net contact force, sensor mesh frame")
    figure.tight_layout()
    try:
        return save_figure_atomically(figure, Path(path))
    finally:
        plt.close(figure)


def pressure_map(table, row: int, path) -> Path:
    """PNG of the normal contact pressure over the membrane at one row of an estimate table."""
    force = table.wrench[row, :3]
    title = f"frame {int(table.frames[row])}, t = {table.t_s[row]:.2f} s, |F| = {np.linalg.norm(force):.2f} N"
    return plot_pressure_field(Path(path), table.vertices, table.triangles, table.normal_pressure[row], title=title)

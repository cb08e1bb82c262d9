"""Pictures a person would rather look at: pressure maps of a membrane estimate."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tactile.files import atomic_path


def save_figure_atomically(figure, path: Path) -> None:
    """Write a matplotlib figure to ``path`` (PNG) through a temporary file and a rename."""
    with atomic_path(path) as temporary:
        figure.savefig(temporary, dpi=120, bbox_inches="tight")


def plot_pressure_map(estimate, path: Path, title: str = "", true_net_force=None) -> None:
    """Top view of the normal contact pressure (kPa) on the membrane, contact vertices marked.

    Args:
        estimate: a `fem.Estimate`.
        path: PNG file to write.
        true_net_force: (3,) N, optional ground truth printed beside the estimate.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    model = estimate.model
    vertices_mm = 1e3 * model.vertices
    mesh = Triangulation(vertices_mm[:, 0], vertices_mm[:, 1], model.triangles)
    pressure_kpa = np.where(model.interior, estimate.normal_pressure, 0.0) / 1e3
    limit = max(float(np.abs(pressure_kpa).max()), 1e-6)
    figure, axes = plt.subplots(figsize=(6.4, 4.8))
    shading = axes.tripcolor(mesh, pressure_kpa, shading="gouraud", cmap="RdBu_r", vmin=-limit, vmax=limit)
    contact = estimate.contact_mask
    axes.plot(vertices_mm[contact, 0], vertices_mm[contact, 1], "k.", markersize=3, label="contact")
    rim = vertices_mm[model.rim]
    centre = rim.mean(axis=0)
    rim = rim[np.argsort(np.arctan2(rim[:, 1] - centre[1], rim[:, 0] - centre[0]))]
    rim = np.vstack([rim, rim[:1]])
    axes.plot(rim[:, 0], rim[:, 1], "-", color="0.4", linewidth=0.8)
    axes.set_aspect("equal")
    axes.set_xlabel("x (mm)")
    axes.set_ylabel("y (mm)")
    force = estimate.net_force
    caption = f"net force [{force[0]:.2f}, {force[1]:.2f}, {force[2]:.2f}] N"
    if true_net_force is not None:
        caption += f"\ntrue [{true_net_force[0]:.2f}, {true_net_force[1]:.2f}, {true_net_force[2]:.2f}] N"
    axes.set_title((title + "\n" if title else "") + caption, fontsize=9)
    figure.colorbar(shading, ax=axes, label="normal pressure (kPa, + into the bubble)")
    if contact.any():
        axes.legend(loc="upper right", fontsize=8)
    save_figure_atomically(figure, path)
    plt.close(figure)

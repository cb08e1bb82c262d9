"""Pictures a person would rather look at: pressure maps of a membrane. Written atomically as PNG."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tactile.files import save_figure_atomic


def save_figure_atomically(figure, path: Path) -> Path:
    """Write a matplotlib figure to ``path`` (PNG) atomically, at the project's picture settings."""
    return save_figure_atomic(figure, path, dpi=120, bbox_inches="tight")


def plot_pressure_field(path: Path, vertices: np.ndarray, triangles: np.ndarray, normal_pressure: np.ndarray,
                        title: str = "", contact: np.ndarray | None = None, rim: np.ndarray | None = None) -> Path:
    """Top view of a normal pressure field on a membrane.

    Args:
        path: PNG file to write.
        vertices: (M, 3) m. triangles: (T, 3) int.
        normal_pressure: (M,) Pa, positive into the bubble (rim values are not drawn).
        contact: optional (M,) bool, vertices marked as in contact.
        rim: optional (R,) int, rim vertices, drawn as the outline and left out of the colours.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    vertices_mm = 1e3 * np.asarray(vertices)
    pressure_kpa = np.asarray(normal_pressure, dtype=float) / 1e3
    if rim is not None:
        pressure_kpa = pressure_kpa.copy()
        pressure_kpa[rim] = 0.0
    limit = max(float(np.abs(pressure_kpa).max()), 1e-6)
    figure, axes = plt.subplots(figsize=(6.4, 4.8))
    mesh = Triangulation(vertices_mm[:, 0], vertices_mm[:, 1], triangles)
    shading = axes.tripcolor(mesh, pressure_kpa, shading="gouraud", cmap="RdBu_r", vmin=-limit, vmax=limit)
    if contact is not None and np.any(contact):
        axes.plot(vertices_mm[contact, 0], vertices_mm[contact, 1], "k.", markersize=3, label="contact")
        axes.legend(loc="upper right", fontsize=8)
    if rim is not None and len(rim):
        outline = vertices_mm[rim]
        centre = outline.mean(axis=0)
        outline = outline[np.argsort(np.arctan2(outline[:, 1] - centre[1], outline[:, 0] - centre[0]))]
        outline = np.vstack([outline, outline[:1]])
        axes.plot(outline[:, 0], outline[:, 1], "-", color="0.4", linewidth=0.8)
    axes.set_aspect("equal")
    axes.set_xlabel("x (mm)")
    axes.set_ylabel("y (mm)")
    axes.set_title(title, fontsize=9)
    figure.colorbar(shading, ax=axes, label="normal pressure (kPa, + into the bubble)")
    try:
        return save_figure_atomically(figure, path)
    finally:
        plt.close(figure)


def plot_pressure_map(estimate, path: Path, title: str = "", true_net_force=None) -> Path:
    """Pressure map of a `fem.Estimate`, its contact vertices marked and its net force in the title.

    Args:
        true_net_force: (3,) N, optional ground truth printed beside the estimate.
    """
    force = estimate.net_force
    caption = f"net force [{force[0]:.2f}, {force[1]:.2f}, {force[2]:.2f}] N"
    if true_net_force is not None:
        caption += f"\ntrue [{true_net_force[0]:.2f}, {true_net_force[1]:.2f}, {true_net_force[2]:.2f}] N"
    model = estimate.model
    return plot_pressure_field(path, model.vertices, model.triangles, estimate.normal_pressure,
                               title=(title + "\n" if title else "") + caption,
                               contact=estimate.contact_mask, rim=model.rim)


def plot_gelsight_reading(path: Path, image: np.ndarray, reading, geometry, true_wrench=None) -> Path:
    """A GelSight tactile image with the reading's contact points and its force in the title.

    Args:
        path: PNG file to write.
        image: (H, W, 3) uint8 RGB tactile image the reading came from.
        reading: its `tactile.TactileReading` (points in the sensor frame, m, on the gel plane).
        geometry: the pad's `tactile.gelsight.geometry.PadGeometry` (pixel scale).
        true_wrench: optional (6,) N, N*m ground truth printed beside the estimate.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    force = reading.wrench[:3]
    caption = f"estimated force [{force[0]:.2f}, {force[1]:.2f}, {force[2]:.2f}] N"
    if true_wrench is not None:
        caption += f"\ntrue [{true_wrench[0]:.2f}, {true_wrench[1]:.2f}, {true_wrench[2]:.2f}] N"
    figure, axes = plt.subplots(figsize=(6.4, 5.0))
    width_mm, height_mm = (1e3 * extent for extent in geometry.size)
    axes.imshow(image, extent=(-width_mm / 2, width_mm / 2, height_mm / 2, -height_mm / 2))
    if len(reading.points):
        axes.plot(1e3 * reading.points[:, 0], 1e3 * reading.points[:, 1], "+", color="yellow", markersize=6,
                  label=f"{len(reading.points)} contact points")
        axes.legend(loc="upper right", fontsize=8)
    axes.set_xlabel("x (mm)")
    axes.set_ylabel("y (mm)")
    axes.set_title(caption, fontsize=9)
    try:
        return save_figure_atomically(figure, path)
    finally:
        plt.close(figure)

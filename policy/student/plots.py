"""A picture of what the student sees: one cloud coloured by its affordance, tactile points marked."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tactile.files import save_figure_atomic


def plot_cloud_affordance(path, observation: dict, affordance: np.ndarray, title: str) -> Path:
    """Two views (from above, from the side) of ``observation``'s real cloud points coloured by
    ``affordance`` (N,) in [0, 1], the pads' contact points marked with red crosses."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    real = np.asarray(observation["cloud_mask"], dtype=bool)
    cloud = np.asarray(observation["cloud"])[real]
    values = np.asarray(affordance)[real]
    tactile = np.asarray(observation["cloud_features"])[real][:, 1] > 0.5
    figure, axes = plt.subplots(1, 2, figsize=(10, 4))
    for axis, (i, j), names in ((axes[0], (0, 1), ("x", "y")), (axes[1], (0, 2), ("x", "z"))):
        image = axis.scatter(cloud[~tactile, i], cloud[~tactile, j], c=values[~tactile], s=6, cmap="viridis",
                             vmin=0, vmax=1)
        if tactile.any():
            axis.scatter(cloud[tactile, i], cloud[tactile, j], marker="x", s=16, c="red", label="tactile points")
            axis.legend(fontsize=7, loc="upper right")
        axis.set_xlabel(f"{names[0]} (m)")
        axis.set_ylabel(f"{names[1]} (m)")
        axis.set_aspect("equal")
    axes[0].set_title("from above")
    axes[1].set_title("from the side")
    figure.colorbar(image, ax=axes, shrink=0.8, label="affordance (VTA)")
    figure.suptitle(title)
    try:
        return save_figure_atomic(figure, Path(path), dpi=110, bbox_inches="tight")
    finally:
        plt.close(figure)

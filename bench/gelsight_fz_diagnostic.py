"""How well the simulated geometry alone determines Fz: a ridge fit on height-map features.

``.venv/bin/python bench/gelsight_fz_diagnostic.py TRAIN TEST [TEST ...]`` fits ``Fz`` by ridge
regression on features of each press's true (simulated) height map: indented volume (sum of
the indentation), largest depth, contact area (cells over the contact threshold), and their
products and powers that a Winkler layer (force ~ volume) or a Hertz-like contact (force ~
depth**1.5 * radius**0.5) would need; fitted on TRAIN, scored on each TEST as RMSE in % of
the set's Fz range (max - min), the measure `tars evaluate gelsight` uses. A gel whose normal
force follows the indented geometry scores low; one whose force depends on something the
geometry does not show (the box gel's contact-point count) cannot.
"""

import sys
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tactile.gelsight.dataset import load  # noqa: E402
from tactile.sim.gelsight_pad import GelSightPadConfig  # noqa: E402


def features(height_maps: np.ndarray, threshold: float = GelSightPadConfig().contact_threshold) -> np.ndarray:
    """(N, F) float64 features of (N, R, C) height maps in m (volume in mm**3, depth in mm,
    area in mm**2 of height-map cells of 0.2536 mm)."""
    h = np.asarray(height_maps, dtype=np.float64) * 1e3  # mm
    cell = (GelSightPadConfig().geometry.metres_per_pixel * GelSightPadConfig().geometry.ray_stride * 1e3) ** 2
    volume = h.sum(axis=(1, 2)) * cell
    depth = h.max(axis=(1, 2))
    area = (h > threshold * 1e3).sum(axis=(1, 2)) * cell
    base = [volume, depth, area, depth * area, depth**1.5 * np.sqrt(area), volume * depth, depth**2, area**2,
            np.sqrt(volume), volume**2]
    return np.stack(base, axis=1)


def fit(x: np.ndarray, y: np.ndarray, alpha: float = 1e-6):
    """Ridge coefficients (standardised features, intercept) of y on x."""
    mean, std = x.mean(0), x.std(0) + 1e-12
    z = np.concatenate([(x - mean) / std, np.ones((len(x), 1))], axis=1)
    w = np.linalg.solve(z.T @ z + alpha * len(x) * np.eye(z.shape[1]), z.T @ y)
    return lambda q: np.concatenate([(q - mean) / std, np.ones((len(q), 1))], axis=1) @ w


def main(train: str, tests: list[str]) -> None:
    data = load(train)
    predict = fit(features(data.height_maps), data.wrenches[:, 2])
    for name, directory in [("train", train)] + [("test", t) for t in tests]:
        d = load(directory)
        fz = d.wrenches[:, 2]
        rmse = np.sqrt(np.mean((predict(features(d.height_maps)) - fz) ** 2))
        print(f"{name:5s} {directory}: {len(fz)} presses, {d.meta['pad'].get('gel_model', 'box')} gel, "
              f"Fz ridge RMSE {rmse:.3f} N = {100 * rmse / np.ptp(fz):.1f}% of range")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        raise SystemExit("usage: bench/gelsight_fz_diagnostic.py TRAIN TEST [TEST ...]")
    main(sys.argv[1], sys.argv[2:])

"""Error tables of estimated net forces against ground truth (per axis, normal and shear)."""

from __future__ import annotations

import numpy as np


def split_normal_shear(forces, normals) -> tuple[np.ndarray, np.ndarray]:
    """Each force split along its normal: (F,) N normal components and (F, 3) N shear parts.

    Args:
        forces: (F, 3) N. normals: (F, 3) unit vectors.
    """
    forces, normals = np.asarray(forces, dtype=float), np.asarray(normals, dtype=float)
    normal = np.einsum("ij,ij->i", forces, normals)
    return normal, forces - normal[:, None] * normals


def error_table(estimated, truth, rows=None, normals=None) -> dict:
    """Errors of net forces against ground truth over some rows.

    Args:
        estimated, truth: (F, 3) N. rows: indices used (default all).
        normals: optional (F, 3) unit contact normals (pointing out of the bubble), to split
            each force into its normal part and its shear (tangential) part.
    Returns:
        dict with ``n``, per-axis ``rmse_n`` (3,), ``corr`` (3,), ``vector_rmse_n``,
        ``magnitude_corr``, ``peak_n`` (largest truth magnitude); with normals also
        ``normal_rmse_n``, ``shear_rmse_n``, ``peak_normal_n``, ``peak_shear_n``.
    """
    estimated, truth = np.asarray(estimated, dtype=float), np.asarray(truth, dtype=float)
    rows = np.arange(len(truth)) if rows is None else np.asarray(rows, dtype=np.int64)
    e, t = estimated[rows], truth[rows]
    error = e - t

    def corr(a, b):
        return float(np.corrcoef(a, b)[0, 1]) if len(a) > 2 and np.std(a) > 0 and np.std(b) > 0 else float("nan")

    table = {"n": int(len(rows)), "rmse_n": np.sqrt(np.mean(error**2, axis=0)).tolist(),
             "corr": [corr(e[:, k], t[:, k]) for k in range(3)],
             "vector_rmse_n": float(np.sqrt(np.mean(np.sum(error**2, axis=1)))),
             "magnitude_corr": corr(np.linalg.norm(e, axis=1), np.linalg.norm(t, axis=1)),
             "peak_n": float(np.max(np.linalg.norm(t, axis=1))) if len(t) else 0.0}
    if normals is not None:
        n = np.asarray(normals, dtype=float)[rows]
        (normal_e, shear_e), (normal_t, shear_t) = split_normal_shear(e, n), split_normal_shear(t, n)
        table.update(normal_rmse_n=float(np.sqrt(np.mean((normal_e - normal_t) ** 2))),
                     shear_rmse_n=float(np.sqrt(np.mean(np.sum((shear_e - shear_t) ** 2, axis=1)))),
                     peak_normal_n=float(np.max(np.abs(normal_t))) if len(t) else 0.0,
                     peak_shear_n=float(np.max(np.linalg.norm(shear_t, axis=1))) if len(t) else 0.0)
    return table

"""Fitting the GelSight linear adjustment: least squares from CNN wrenches to simulator wrenches.

The map itself, its application and its file live in `tactile.gelsight.adjustment`.
"""

from __future__ import annotations

import numpy as np

from tactile.gelsight.adjustment import GelSightAdjustment, wrench_rows


def fit_adjustment(predicted, target, ridge: float = 0.0) -> GelSightAdjustment:
    """Least-squares affine map from ``predicted`` to ``target`` wrenches.

    Args:
        predicted: (N, 6) N, N*m, CNN outputs.
        target: (N, 6) N, N*m, simulator (or reference) wrenches of the same samples.
        ridge: >= 0, Tikhonov weight pulling ``matrix`` towards the identity (in units of the
            predicted wrenches squared; 0 is plain least squares).

    Returns:
        The fitted ``GelSightAdjustment``. Needs N >= 7 samples when ``ridge == 0``.
    """
    predicted = wrench_rows("predicted", predicted)
    target = wrench_rows("target", target)
    if len(predicted) != len(target):
        raise ValueError(f"target: expected {len(predicted)} rows like predicted, got {len(target)}")
    if not (np.isfinite(ridge) and ridge >= 0):
        raise ValueError(f"ridge: expected a non-negative number, got {ridge!r}")
    if ridge == 0 and len(predicted) < 7:
        raise ValueError(f"predicted: expected at least 7 paired samples for a 6 x 6 + bias fit, got {len(predicted)}")
    design = np.hstack([predicted, np.ones((len(predicted), 1))])  # (N, 7)
    prior = np.vstack([np.eye(6), np.zeros((1, 6))])  # (7, 6): identity map, zero bias
    penalty = ridge * np.diag([1.0] * 6 + [0.0])
    solution = np.linalg.lstsq(design.T @ design + penalty, design.T @ target + penalty @ prior, rcond=None)[0]
    return GelSightAdjustment(solution[:6].T, solution[6])

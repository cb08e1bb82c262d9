"""Scoring a wrench model and the contact detector on a dataset.

Per wrench axis: RMSE, MAE and the label range (max - min), for the CNN with its linear
adjustment and for the summed-difference linear baseline; the contact-mask IoU of
``contact.contact_mask`` against the simulator's mask, over presses whose normal force
exceeds ``force_threshold``.
"""

from __future__ import annotations

import numpy as np

from tactile.gelsight.adjustment import GelSightAdjustment
from tactile.gelsight import baseline
from tactile.progress import progress_bar
from tactile.gelsight.contact import ContactConfig, contact_mask, iou, true_mask_image
from tactile.gelsight.dataset import Dataset
from tactile.gelsight.geometry import PadGeometry
from tactile.gelsight.network import WrenchCNN

AXES = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
BATCH = 64


def axis_errors(predicted: np.ndarray, labels: np.ndarray) -> dict:
    """Per-axis ``rmse``, ``mae``, ``range`` and ``rmse_fraction`` (rmse / range) of (N, 6) wrenches."""
    error = predicted - labels
    spread = labels.max(0) - labels.min(0)
    rmse = np.sqrt(np.mean(error ** 2, axis=0))
    return {axis: {"rmse": float(rmse[i]), "mae": float(np.mean(np.abs(error[:, i]))), "range": float(spread[i]),
                   "rmse_fraction": float(rmse[i] / spread[i]) if spread[i] > 0 else float("nan")}
            for i, axis in enumerate(AXES)}


def evaluate(model: WrenchCNN, adjustment: GelSightAdjustment, baseline_coefficients, data: Dataset,
             geometry: PadGeometry, contact: ContactConfig | None = None, force_threshold: float = 0.5,
             progress: bool = True) -> dict:
    """Metrics of ``model`` + ``adjustment`` and of the baseline on ``data``.

    Returns a dict: ``cnn`` and ``baseline`` (``axis_errors``), ``iou`` (mean over presses with
    ``-Fz > force_threshold`` N), ``iou_median``, ``iou_pooled`` (intersection over union summed
    over those presses), ``iou_presses`` and ``samples``.
    """
    contact = contact or ContactConfig()
    labels = np.asarray(data.wrenches, dtype=np.float64)
    predictions, features, ious = [], [], []
    intersection = union = 0
    for start in progress_bar(range(0, len(data), BATCH), desc="evaluate", disable=not progress):
        images = np.asarray(data.images[start:start + BATCH])
        references = np.asarray(data.references[start:start + BATCH])
        predictions.append(model.predict(images, references))
        features.append(baseline.features(images, references, geometry))
        for i in range(len(images)):
            if -labels[start + i, 2] <= force_threshold:
                continue
            predicted = contact_mask(images[i], references[i], geometry, contact)
            truth = true_mask_image(data.masks[start + i], geometry)
            ious.append(iou(predicted, truth))
            intersection += int(np.logical_and(predicted, truth).sum())
            union += int(np.logical_or(predicted, truth).sum())
    cnn = adjustment.apply(np.concatenate(predictions))
    linear = baseline.predict(np.concatenate(features), baseline_coefficients)
    return {"samples": len(data), "cnn": axis_errors(cnn, labels), "baseline": axis_errors(linear, labels),
            "iou": float(np.mean(ious)) if ious else float("nan"),
            "iou_median": float(np.median(ious)) if ious else float("nan"),
            "iou_pooled": intersection / union if union else float("nan"),
            "iou_presses": len(ious), "force_threshold": force_threshold}


def table(metrics: dict) -> str:
    """The metrics as a plain-text table (errors in N and N*m; % of each label range)."""
    lines = [f"{'axis':<5}{'range':>10}{'CNN rmse':>11}{'CNN mae':>10}{'% range':>9}"
             f"{'base rmse':>11}{'% range':>9}"]
    for axis in AXES:
        c, b = metrics["cnn"][axis], metrics["baseline"][axis]
        lines.append(f"{axis:<5}{c['range']:>10.4f}{c['rmse']:>11.4f}{c['mae']:>10.4f}"
                     f"{100 * c['rmse_fraction']:>8.1f}%{b['rmse']:>11.4f}{100 * b['rmse_fraction']:>8.1f}%")
    lines.append(f"contact IoU (presses with |Fz| > {metrics['force_threshold']} N, n={metrics['iou_presses']}): "
                 f"mean {metrics['iou']:.3f}, median {metrics['iou_median']:.3f}, pooled {metrics['iou_pooled']:.3f}")
    return "\n".join(lines)

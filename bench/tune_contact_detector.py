"""Coordinate search of the GelSight contact detector's mask parameters on training presses.

Run: ``.venv/bin/python bench/tune_contact_detector.py TRAIN_DIR [--presses 500]`` with a
training dataset of ``tars simulate gelsight`` (the shipped defaults of
``tactile.gelsight.contact.ContactConfig`` were chosen this way on the seed-3 training set,
``/tmp/gs7/train_s3`` in ``data/gelsight/README.md``; about 3 minutes on one core).

Scored: the mean IoU of ``contact_mask`` against the simulator's mask over the first
``--presses`` presses with more than 0.5 N of normal force (as ``tars evaluate gelsight``
scores it). Two rounds over the parameters of the mask only: the marker closing and the
light azimuth also shape the reconstructed gel height, which the wrench CNN takes as an
input, so they are left alone. Prints each improvement and the final configuration.
"""

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tactile.gelsight import dataset  # noqa: E402
from tactile.gelsight.contact import ContactConfig, contact_mask, iou, true_mask_image  # noqa: E402
from tactile.sim.gelsight_pad import GelSightPadConfig  # noqa: E402

CANDIDATES = {
    "threshold": (6.0, 8.0, 10.0, 13.0),
    "relative_threshold": (0.2, 0.25, 0.3, 0.35, 0.4),
    "erode": (2.0, 4.0, 6.0, 8.0),
    "erode_fraction": (0.15, 0.3, 0.45),
    "plateau_fraction": (0.35, 0.5, 0.65),
    "blur_sigma": (0.5, 1.0, 2.0),
    "morphology_kernel": (3, 5, 7),
    "rim_band": (3, 5, 8),
}
ROUNDS = 2
FORCE_THRESHOLD = 0.5  # N, as tars evaluate gelsight


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path, help="a training dataset of `tars simulate gelsight`")
    parser.add_argument("--presses", type=int, default=500)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    geometry = GelSightPadConfig().geometry
    data = dataset.load(args.data)
    chosen = np.flatnonzero(-np.asarray(data.wrenches)[:, 2] > FORCE_THRESHOLD)[:args.presses]
    images, references = np.asarray(data.images[chosen]), np.asarray(data.references[chosen])
    truths = [true_mask_image(data.masks[i], geometry) for i in chosen]

    def score(config: ContactConfig) -> float:
        return float(np.mean([iou(contact_mask(image, reference, geometry, config), truth)
                              for image, reference, truth in zip(images, references, truths)]))

    best = ContactConfig()
    best_score = score(best)
    print(f"{len(chosen)} presses of {args.data}; current defaults: mean IoU {best_score:.4f}")
    for round_ in range(ROUNDS):
        for name, values in CANDIDATES.items():
            for value in values:
                if getattr(best, name) == value:
                    continue
                candidate = replace(best, **{name: value})
                candidate_score = score(candidate)
                if candidate_score > best_score + 1e-4:
                    best, best_score = candidate, candidate_score
                    print(f"  {name} = {value}: mean IoU {best_score:.4f}")
        print(f"after round {round_ + 1}: mean IoU {best_score:.4f}")
    print("chosen:", {name: getattr(best, name) for name in CANDIDATES})


if __name__ == "__main__":
    main()

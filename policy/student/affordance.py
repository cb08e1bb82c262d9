"""VTA, the visuo-tactile affordance: a PointNet++ that scores each cloud point in [0, 1] for
"the pads touch here" (`policy.networks.pointnet2`, labels from `policy.student.labels`).

Input per point: the normalised xyz (`policy.student.inputs.normalised_points`) and, for the
hindsight label only, the modality one-hot [visual, tactile]. The contact label's network gets
no modality flag, as in the TARS code. A trained VTA lives in a folder: ``vta.pt`` (weights),
``config.json`` (label, network config, training command, held-out metrics).
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from policy.networks.pointnet2 import PointNet2Config, PointNet2Segmenter
from policy.student.inputs import normalised_points
from tactile.files import write_json_atomic, write_torch_atomic

LABELS = ("contact", "hindsight")
KIND = "vta"


def modality_features(label: str) -> int:
    """Per-point input features besides xyz: 2 (the one-hot) for hindsight, 0 for contact."""
    if label not in LABELS:
        raise ValueError(f"label: expected one of {LABELS}, got {label!r}")
    return 2 if label == "hindsight" else 0


class AffordanceModel:
    """A VTA network with the label it was trained on.

    Args:
        label: ``"contact"`` or ``"hindsight"``.
        config: the PointNet++ layout.
    """

    def __init__(self, label: str, config: PointNet2Config | None = None):
        self.label = label
        self.config = config or PointNet2Config()
        self.network = PointNet2Segmenter(modality_features(label), self.config)
        self.info: dict = {}

    def logits(self, points: torch.Tensor, one_hot: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """(B, N) logits; points (B, N, 3) normalised, one_hot (B, N, 2) [visual, tactile], mask (B, N) bool."""
        features = one_hot if modality_features(self.label) else None
        return self.network(points, features, mask)

    @torch.no_grad()
    def predict(self, observation: dict) -> np.ndarray:
        """(N,) float32 affordance of one observation's cloud, 0 on empty slots."""
        self.network.eval()
        mask = torch.as_tensor(np.asarray(observation["cloud_mask"], dtype=bool))[None]
        points = torch.as_tensor(normalised_points(observation))[None]
        one_hot = torch.as_tensor(np.asarray(observation["cloud_features"], dtype=np.float32))[None]
        return (torch.sigmoid(self.logits(points, one_hot, mask)) * mask)[0].numpy()

    def save(self, directory, info: dict) -> Path:
        """Write ``vta.pt`` and ``config.json`` (with ``info``: command, metrics) into ``directory``."""
        directory = Path(directory)
        write_torch_atomic(directory / "vta.pt", self.network.state_dict())
        self.info = {"format_version": 1, "kind": KIND, "label": self.label, "network": asdict(self.config), **info}
        write_json_atomic(directory / "config.json", self.info)
        return directory

    @classmethod
    def load(cls, directory) -> "AffordanceModel":
        """Read a VTA folder; ``ValueError`` naming the file when it is missing or not a VTA."""
        directory = Path(directory)
        try:
            info = json.loads((directory / "config.json").read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise ValueError(f"vta: {str(directory / 'config.json')!r} is not a readable VTA config ({error})") from error
        if info.get("kind") != KIND:
            raise ValueError(f"vta: {str(directory)!r} holds a {info.get('kind')!r}, not a VTA")
        network = {k: tuple(tuple(x) if isinstance(x, list) else x for x in v) if isinstance(v, list) else v
                   for k, v in info["network"].items()}
        model = cls(info["label"], PointNet2Config(**network))
        try:
            model.network.load_state_dict(torch.load(directory / "vta.pt", map_location="cpu", weights_only=True))
        except (OSError, RuntimeError) as error:
            raise ValueError(f"vta: {str(directory / 'vta.pt')!r} does not hold this VTA's weights ({error})") from error
        model.network.eval()
        model.info = info
        return model

"""The trained student as a policy: VTA (optional) then VTP on what a real robot sees.

A student folder (written by `policy.learn.dagger.train_student`) holds ``student.pt`` (the
`VTPNetwork` weights with its proprioception normalisation), ``config.json`` (``kind``
``"vtp_student"``, the network config, the cloud's point count, the training settings and
command) and, if it uses an affordance network, ``vta/`` (a copy of that VTA folder), so the
folder is all a user needs.

Acting: ``deterministic`` returns the mean of the mixture's most likely component; otherwise it
samples from the mixture (the TARS paper's test-time rule) with its own seeded generator.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from policy.student.inputs import student_cloud, student_inputs, without_touch

KIND = "vtp_student"


def is_student_folder(path) -> bool:
    """Whether ``path`` is a folder holding a student (``student.pt``)."""
    return (Path(path) / "student.pt").is_file()


def read_student_config(path) -> dict:
    """A student folder's ``config.json``; ``ValueError`` naming it when unreadable or foreign."""
    file = Path(path) / "config.json"
    try:
        info = json.loads(file.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"policy: {str(file)!r} is not a readable student config ({error})") from error
    if info.get("kind") != KIND:
        raise ValueError(f"policy: {str(path)!r} holds a {info.get('kind')!r}, not a {KIND}")
    return info


def vta_weights(path, info: dict | None = None) -> bytes | None:
    """The bytes of the affordance network's ``vta.pt`` that the student folder ``path`` carries,
    None when it reads none (``info``: its `read_student_config`, read here when not given)."""
    info = read_student_config(path) if info is None else info
    return (Path(path) / "vta" / "vta.pt").read_bytes() if info.get("vta") else None


def load_student(path, argument: str) -> "StudentPolicy":
    """The `StudentPolicy` in folder ``path``; ``ValueError`` naming the command's ``argument``
    when it is no student folder."""
    try:
        return StudentPolicy(path)
    except (OSError, ValueError) as error:
        raise ValueError(f"{argument}: expected a student folder, got {str(path)!r} ({error})") from error


def student_digest(path) -> str:
    """16 hex digits of the SHA-256 of a student folder's ``student.pt``."""
    import hashlib

    return hashlib.sha256((Path(path) / "student.pt").read_bytes()).hexdigest()[:16]


# The config.json keys that describe how a student folder's own training stage made it.
STAGE_KEYS = ("command", "resumed_with", "init", "aggregate", "teacher", "best", "consistency", "average")


def fold_stage(info: dict) -> list:
    """Ready a student's ``config.json`` dict ``info`` for a stage that starts from it: its own stage
    (the `STAGE_KEYS` it has) is appended to its ``earlier_stages``, and the list and the stage's
    ``consistency`` and ``average`` records are removed from ``info``. Returns the list."""
    earlier = info.pop("earlier_stages", []) + [{key: info[key] for key in STAGE_KEYS if key in info}]
    for key in ("consistency", "average"):
        info.pop(key, None)
    return earlier


def check_same_inputs(first, other, first_path, other_path, argument: str, first_name: str) -> None:
    """ValueError, naming ``argument``, when the students ``first`` and ``other`` (loaded from
    ``first_path`` and ``other_path``; ``first_name`` says what the first one is) differ in
    network, cloud, ablations or VTA weights: they must read the same inputs alike."""
    keys = ("network", "points")
    differ = [key for key in keys if first.info.get(key) != other.info.get(key)]
    if (first.modality_flags, first.touch) != (other.modality_flags, other.touch):
        differ.append("modality flags or touch")
    if vta_weights(first_path, first.info) != vta_weights(other_path, other.info):
        differ.append("VTA")
    if differ:
        raise ValueError(f"{argument}: the student in {str(other_path)!r} differs from {first_name} "
                         f"{str(first_path)!r} in {differ}")


def student_environment(path, downsample: int = 1, tactile_source: str = "oracle",
                        gelsight_model=None) -> tuple[str, dict]:
    """(observation mode, environment keywords) the student in folder ``path`` reads: full mode
    with its cloud, ``downsample`` times fewer points for the DS test, the pads read through
    ``tactile_source`` (and, with the GelSight source, the wrench CNN in ``gelsight_model`` if
    given; `policy.envs.base`)."""
    kwargs = {"cloud": student_cloud(int(read_student_config(path)["points"]), downsample),
              "tactile_source": tactile_source}
    if gelsight_model is not None:
        kwargs["gelsight_model"] = str(gelsight_model)
    return "full", kwargs


class StudentNetworkPolicy:
    """A `VTPNetwork` (and optional affordance model) acting on full observations.

    Args:
        network: the student network.
        vta: an `AffordanceModel` or None (affordance 1 on every real point).
        deterministic: most likely component's mean (True) or a sample of the mixture.
        seed: seeds the sampling generator.
        modality_flags: points carry the [tactile, visual] one-hot (False: all read as visual).
        touch: the student reads the pads (False: vision only, `policy.student.inputs.without_touch`).
    """

    def __init__(self, network, vta=None, deterministic: bool = True, seed: int = 0, modality_flags: bool = True,
                 touch: bool = True):
        import torch

        self.network = network
        self.vta = vta
        self.deterministic = deterministic
        self.generator = torch.Generator().manual_seed(seed)
        self.modality_flags = modality_flags
        self.touch = touch

    def inputs(self, observation: dict) -> dict:
        """`policy.student.inputs.student_inputs` with this student's affordance and ablations."""
        if not self.touch:
            observation = without_touch(observation)
        affordance = None if self.vta is None else self.vta.predict(observation)
        return student_inputs(observation, affordance, self.modality_flags)

    def act(self, inputs: dict) -> np.ndarray:
        """(ACTION_DIM,) float64 action from one observation's network inputs."""
        import torch

        self.network.eval()
        batch = {key: torch.as_tensor(value)[None] for key, value in inputs.items()}
        with torch.no_grad():
            mixture = self.network(batch["points"], batch["features"], batch["mask"], batch["proprio"])
        action = mixture.mode() if self.deterministic else mixture.sample(self.generator)
        return action[0].double().numpy()

    def __call__(self, observation: dict) -> np.ndarray:
        return self.act(self.inputs(observation))


class StudentPolicy(StudentNetworkPolicy):
    """A shipped or trained student folder as a policy (see the module docstring)."""

    def __init__(self, path, deterministic: bool = True, seed: int = 0):
        import torch

        from policy.networks.vtp import VTPConfig, VTPNetwork
        from policy.student.affordance import AffordanceModel

        path = Path(path)
        info = read_student_config(path)
        network = VTPNetwork(VTPConfig.from_dict(info["network"]))
        try:
            network.load_state_dict(torch.load(path / "student.pt", map_location="cpu", weights_only=True))
        except (OSError, RuntimeError) as error:
            raise ValueError(f"policy: {str(path / 'student.pt')!r} does not hold this student's weights "
                             f"({error})") from error
        vta = AffordanceModel.load(path / "vta") if info.get("vta") else None
        settings = info.get("config", {})
        super().__init__(network, vta, deterministic, seed, modality_flags=settings.get("modality_flags", True),
                         touch=settings.get("touch", True))
        self.name = str(path)
        self.info = info

"""Synthetic GelSight Mini datasets: MuJoCo presses rendered by the optical model.

A dataset is a directory of ``.npy`` arrays plus ``meta.json`` (format version, the generating
configuration and each sample's indenter family). The directory is written as one set: staged
beside the target and swapped in whole (`tactile.files.replace_output_set`), so a re-run over an
earlier dataset never mixes the two and an interrupted one leaves the earlier dataset as it was.
Loading checks every array's type and shape against ``meta.json`` and the labels for NaN.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from tactile.files import replace_output_set, write_json_atomic, write_npy_atomic
from tactile.gelsight.geometry import PadGeometry
from tactile.progress import progress_bar
from tactile.gelsight.optics import OpticalConfig, Randomization, render, render_reference
from tactile.sim.gelsight_pad import GelSightPadConfig
from tactile.sim.gelsight_press import PRESS_PAD, PressLoad, simulate_press
from tactile.sim.indenters import FAMILY_SETS, random_indenter

FORMAT_VERSION = 1
ARRAYS = ("references", "images", "height_maps", "masks", "wrenches")
# A dataset folder's set: its arrays, meta.json, and the metrics.json `tars evaluate gelsight` adds
# (it describes these presses, so a new dataset in the folder drops it).
DATASET_FILES = tuple(f"{name}.npy" for name in ARRAYS) + ("meta.json", "metrics.json")


@dataclass(frozen=True)
class LoadRanges:
    """How presses are drawn.

    Attributes:
        normal: (min, max) N, normal force.
        shear_fraction: largest tangential force as a fraction of the normal force (below the
            gel's friction coefficient of 1, so the indenter sticks).
        twist_arm: m, largest twist as ``twist_arm * normal`` (below the gel's torsional
            friction of 3 mm).
        position_fraction: largest offset of the indenter from the pad centre, as a fraction
            of the half width and half height.
    """

    normal: tuple = (0.3, 6.0)
    shear_fraction: float = 0.5
    twist_arm: float = 0.0018
    position_fraction: float = 0.6

    def __post_init__(self):
        normal = tuple(self.normal)
        if len(normal) != 2 or not all(np.isfinite(normal)) or not 0 < normal[0] <= normal[1]:
            raise ValueError(f"normal: expected (min, max) N with 0 < min <= max, got {self.normal!r}")
        object.__setattr__(self, "normal", tuple(float(value) for value in normal))
        for name in ("shear_fraction", "twist_arm", "position_fraction"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: expected a finite number >= 0, got {value!r}")
        if self.position_fraction > 1:
            raise ValueError(f"position_fraction: expected at most 1 (the pad's edge), got {self.position_fraction!r}")

    def sample(self, rng: np.random.Generator, geometry: PadGeometry) -> PressLoad:
        """Draw one ``PressLoad``."""
        normal = rng.uniform(*self.normal)
        angle = rng.uniform(-np.pi, np.pi)
        shear = rng.uniform(0, self.shear_fraction) * normal * np.array([np.cos(angle), np.sin(angle)])
        half = np.asarray(geometry.size) / 2 * self.position_fraction
        return PressLoad(normal=normal, shear=tuple(shear), twist=rng.uniform(-1, 1) * self.twist_arm * normal,
                         position=tuple(rng.uniform(-half, half)), yaw=0.0)


@dataclass(frozen=True)
class DatasetConfig:
    """What a generated dataset contains.

    Attributes:
        samples: number of presses.
        seed: seed of the dataset's generator.
        indenters: indenter family set (`tactile.sim.indenters.FAMILY_SETS`): the training
            families, the held-out one, or the grasp set (objects wider than the pad).
        loads: ranges of the press loads.
        randomization: domain randomisation of the optics.
    """

    samples: int
    seed: int
    indenters: str = field(default="train", metadata={"choices": tuple(FAMILY_SETS)})
    loads: LoadRanges = field(default_factory=LoadRanges)
    randomization: Randomization = field(default_factory=Randomization)

    def __post_init__(self):
        if isinstance(self.samples, bool) or not isinstance(self.samples, (int, np.integer)) or self.samples < 1:
            raise ValueError(f"samples: expected a positive integer, got {self.samples!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"seed: expected a non-negative integer, got {self.seed!r}")
        if self.indenters not in FAMILY_SETS:
            raise ValueError(f"indenters: expected one of {tuple(FAMILY_SETS)}, got {self.indenters!r}")


@dataclass(frozen=True)
class Dataset:
    """A loaded dataset (arrays are read-only memory maps).

    Attributes:
        references, images: (N, H, W, 3) uint8 RGB, untouched and pressed gel.
        height_maps: (N, R, C) float32, m, simulated indentation.
        masks: (N, R, C) bool, simulator contact mask.
        wrenches: (N, 6) float64, N and N*m, load on the pad in the sensor frame.
        families: indenter family of each sample.
        meta: the contents of ``meta.json``.
    """

    references: np.ndarray
    images: np.ndarray
    height_maps: np.ndarray
    masks: np.ndarray
    wrenches: np.ndarray
    families: tuple
    meta: dict

    def __len__(self) -> int:
        return len(self.wrenches)


def generate(config: DatasetConfig, pad: GelSightPadConfig | None = None, optics: OpticalConfig | None = None,
             progress: bool = True) -> dict:
    """Simulate and render ``config.samples`` presses.

    Each sample has its own generator spawned from ``config.seed``, so sample ``i`` does not
    depend on how many samples are made. Returns a dict of the arrays in ``ARRAYS`` and
    ``families`` (list of str). The pad defaults to ``PRESS_PAD`` (the taxel gel).
    """
    pad = pad or PRESS_PAD
    optics = optics or OpticalConfig()
    geometry = pad.geometry
    families = FAMILY_SETS[config.indenters]
    out = {
        "references": np.empty((config.samples, *geometry.image_shape, 3), np.uint8),
        "images": np.empty((config.samples, *geometry.image_shape, 3), np.uint8),
        "height_maps": np.empty((config.samples, *geometry.grid_shape), np.float32),
        "masks": np.empty((config.samples, *geometry.grid_shape), bool),
        "wrenches": np.empty((config.samples, 6)),
        "families": [],
    }
    seeds = np.random.SeedSequence(config.seed).spawn(config.samples)
    for i in progress_bar(range(config.samples), desc="presses", disable=not progress):
        rng = np.random.default_rng(seeds[i])
        family = families[int(rng.integers(len(families)))]
        frame = simulate_press(random_indenter(family, rng), config.loads.sample(rng, geometry), rng, pad)
        sample_optics = config.randomization.sample(optics, rng)
        out["references"][i] = render_reference(geometry, sample_optics, rng)
        out["images"][i] = render(frame.height_map, frame.wrench, geometry, sample_optics, rng)
        out["height_maps"][i] = frame.height_map
        out["masks"][i] = frame.mask
        out["wrenches"][i] = frame.wrench
        out["families"].append(family)
    return out


def save(directory, arrays: dict, config: DatasetConfig, pad: GelSightPadConfig, optics: OpticalConfig,
         command: str = "") -> Path:
    """Write ``arrays`` (from ``generate``) to ``directory`` as one set (staged and swapped in whole;
    other files in the folder are kept, an earlier dataset's files are replaced)."""
    directory = Path(directory)
    with replace_output_set(directory, DATASET_FILES) as staging:
        for name in ARRAYS:
            write_npy_atomic(staging / f"{name}.npy", arrays[name])
        meta = {"format_version": FORMAT_VERSION, "kind": "gelsight_dataset", "samples": len(arrays["wrenches"]),
                "config": asdict(config), "pad": asdict(pad), "optics": asdict(optics),
                "families": list(arrays["families"]), "command": command}
        write_json_atomic(staging / "meta.json", meta, indent=1, default=float)
    return directory


def load(directory) -> Dataset:
    """Open a dataset written by ``save``; raises ``ValueError`` naming the file and what is missing,
    corrupt or inconsistent (a field of meta.json, an array's type or shape, a NaN label)."""
    from tactile import fields

    directory = Path(directory)
    meta_path = directory / "meta.json"
    if not meta_path.is_file():
        raise ValueError(f"data: no meta.json in {str(directory)!r}; not a (complete) GelSight dataset")
    try:
        meta = json.loads(meta_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"data: corrupt meta.json in {str(directory)!r}: {error}") from error
    source = f"data: {meta_path}"
    meta = fields.mapping(source, "(top level)", meta)
    if meta.get("kind") != "gelsight_dataset" or meta.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"data: expected a GelSight dataset of format {FORMAT_VERSION}, got kind "
                         f"{meta.get('kind')!r} version {meta.get('format_version')!r}")
    samples = fields.number(source, "samples", fields.required(source, "", meta, "samples"), 1, None, integer=True)
    families = fields.required(source, "", meta, "families")
    if not isinstance(families, list) or len(families) != samples or not all(isinstance(f, str) for f in families):
        raise fields.FieldError(f"{source}: families: expected {samples} indenter family names, got "
                                f"{type(families).__name__} of {len(families) if isinstance(families, list) else '?'}")
    for key in ("config", "pad", "optics"):
        fields.mapping(source, key, fields.required(source, "", meta, key))
    arrays = {}
    for name in ARRAYS:
        path = directory / f"{name}.npy"
        try:
            arrays[name] = np.load(path, mmap_mode="r")
        except (OSError, ValueError, EOFError) as error:
            raise ValueError(f"data: cannot read {name}.npy in {str(directory)!r}: {error}") from error
        if arrays[name].ndim == 0 or len(arrays[name]) != samples:
            raise ValueError(f"data: {path} holds {len(arrays[name]) if arrays[name].ndim else 0} samples, "
                             f"meta.json says {samples}")
    _check_arrays(directory, arrays)
    return Dataset(families=tuple(families), meta=meta, **arrays)


def _check_arrays(directory: Path, arrays: dict) -> None:
    """Types and shapes of a dataset's arrays, and finite labels."""
    images, references = arrays["images"], arrays["references"]
    for name in ("images", "references"):
        array = arrays[name]
        if array.dtype != np.uint8:
            hint = " (an image scaled to [0, 1]?)" if array.dtype.kind == "f" else ""
            raise ValueError(f"data: {directory / (name + '.npy')}: expected uint8 RGB images (grey levels 0-255), got "
                             f"{array.dtype}{hint}")
        if array.ndim != 4 or array.shape[3] != 3:
            raise ValueError(f"data: {directory / (name + '.npy')}: expected (N, H, W, 3) images, got shape "
                             f"{array.shape}")
    if images.shape != references.shape:
        raise ValueError(f"data: images.npy {images.shape} and references.npy {references.shape} in {str(directory)!r} "
                         "differ in shape")
    wrenches = arrays["wrenches"]
    if wrenches.ndim != 2 or wrenches.shape[1] != 6 or wrenches.dtype.kind != "f":
        raise ValueError(f"data: {directory / 'wrenches.npy'}: expected (N, 6) float wrenches in N and N*m, got "
                         f"{wrenches.dtype} of shape {wrenches.shape}")
    finite = np.isfinite(np.asarray(wrenches)).all(axis=1)
    if not finite.all():
        raise ValueError(f"data: {directory / 'wrenches.npy'}: sample {int(np.argmin(finite))} has a NaN or inf label "
                         f"({int((~finite).sum())} samples in all)")
    for name in ("height_maps", "masks"):
        array = arrays[name]
        if array.ndim != 3:
            raise ValueError(f"data: {directory / (name + '.npy')}: expected (N, rows, columns), got shape "
                             f"{array.shape}")


def concatenate(datasets: list[Dataset]) -> Dataset:
    """One in-memory dataset of several made with the same pad and optical model (for example
    training sets of different seeds); ``meta`` lists the parts' configs and commands.
    ``ValueError`` when the parts were made with different pads (which hold the image size) or
    optics."""
    if not datasets:
        raise ValueError("data: expected at least one dataset, got none")
    first = datasets[0]
    for number, part in enumerate(datasets[1:], start=2):
        for key in ("pad", "optics"):
            if part.meta.get(key) != first.meta.get(key):
                raise ValueError(f"data: datasets 1 and {number} were made with different {key} configurations; "
                                 f"train on datasets of one sensor model")
    if len(datasets) == 1:
        return first
    arrays = {name: np.concatenate([getattr(part, name) for part in datasets]) for name in ARRAYS}
    families = tuple(family for part in datasets for family in part.families)
    meta = {"format_version": FORMAT_VERSION, "kind": "gelsight_dataset", "samples": len(families),
            "config": [part.meta["config"] for part in datasets], "pad": first.meta["pad"],
            "optics": first.meta["optics"], "families": list(families),
            "command": [part.meta.get("command", "") for part in datasets]}
    return Dataset(families=families, meta=meta, **arrays)

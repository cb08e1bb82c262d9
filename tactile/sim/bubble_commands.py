"""``tars simulate bubble``: simulate presses of every indenter and write recordings.

``policy/cli.py`` dispatches to `add_simulate_bubble_arguments` and `run_simulate_bubble`;
`simulate_recordings` is the same job as a function.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

# Indenter sizes, m: sphere radius, cylinder face radius, box-edge half-length, plate
# half-width (40 x 30 mm plate), irregular cluster radius.
INDENTER_SIZES = {"sphere": 0.008, "cylinder": 0.006, "box_edge": 0.015, "plate": 0.02, "irregular": 0.012}
# `tars simulate bubble`'s set in --out: sim-bubble.json and the sim-<kind>-<k>/ recordings
SIMULATE_OUTPUTS = ("sim-*",)


def simulate_recordings(out: str | Path, presses: int = 3, seed: int = 0, width: int = 320,
                        height: int = 240, indenters: tuple[str, ...] = tuple(INDENTER_SIZES),
                        frame_every: int = 20, sensor_json: str | Path | None = None,
                        progress: bool = True) -> list[dict]:
    """Simulate ``presses`` presses of each indenter and write ``out/sim-<kind>-<k>/`` recordings.

    ``out`` is written as one set (`tactile.files.replace_output_set`): an earlier run's
    recordings there are replaced whole, and an interrupted run leaves them as they were.

    Args:
        out: output directory. presses: presses per indenter, >= 1. seed: seeds placements,
            depths, slide directions, the irregular shapes and the printed pattern.
        width, height: camera image size, px. indenters: kinds to simulate.
        frame_every: simulation steps (1 ms each) per recorded frame.
        sensor_json: where to write the sensor description too (besides ``out/sim-bubble.json``),
            after the recordings are in place.
        progress: show a progress bar over simulation steps.

    Returns:
        One summary dict per recording (name, frames, peak forces, pressure rise,
        penetration and deflection).
    """
    from tactile.commands import check_output_file, check_output_folder
    from tactile.files import replace_output_set, write_json_atomic
    from tactile.sim.bubble import INDENTER_KINDS

    if int(presses) != presses or presses < 1:
        raise ValueError(f"presses: expected an integer >= 1 per indenter, got {presses!r}")
    unknown = [kind for kind in indenters if kind not in INDENTER_KINDS]
    if unknown or not indenters:
        raise ValueError(f"indenters: expected a non-empty subset of {INDENTER_KINDS}, got {indenters!r}")
    out = check_output_folder(Path(out), SIMULATE_OUTPUTS)
    if sensor_json is not None:
        check_output_file(sensor_json, "--sensor-json")
    with replace_output_set(out, SIMULATE_OUTPUTS) as staging:
        summaries, description = _simulate_into(staging, presses, seed, width, height, indenters, frame_every,
                                                progress)
    if sensor_json is not None:
        write_json_atomic(sensor_json, description)
    return summaries


def _simulate_into(staging: Path, presses, seed, width, height, indenters, frame_every, progress):
    """The work of `simulate_recordings`, written into ``staging`` (swapped onto ``out`` after);
    returns the summaries and the sensor description."""
    from tactile.sim.bubble import (BubbleSimConfig, BubbleSimulation, Indenter, PressPlan, random_plans,
                                    simulate_press, parked_pose)
    from tactile.sim.bubble_camera import BubbleCamera, membrane_texcoords, pattern_texture, render_rgbd
    from tactile.files import write_json_atomic
    from tactile.progress import progress_bar
    from tactile.sim.bubble_recording import sensor_description, write_recording

    rng = np.random.default_rng(seed)
    config = BubbleSimConfig()
    camera = BubbleCamera.like_real_sensor(width, height)
    rest, triangles, rim = config.mesh()
    texcoords = membrane_texcoords(rest, rim)
    texture = pattern_texture(rng)
    description = sensor_description(config, camera, rim)
    write_json_atomic(staging / "sim-bubble.json", description)
    reference = BubbleSimulation(config, Indenter("sphere", 0.01), parked_pose(config)).inflate()
    jobs = [(kind, k, plan) for kind in indenters
            for k, plan in enumerate(random_plans(reference.vertices, rim, presses, rng))]
    jobs = [(kind, k, PressPlan(**{**plan.__dict__, "frame_every": frame_every})) for kind, k, plan in jobs]
    summaries = []
    total = sum(len(plan.servo_targets()) for _, _, plan in jobs)
    with progress_bar(total=total, desc="simulate bubble", unit="step", disable=not progress) as bar:
        for kind, k, plan in jobs:
            indenter = Indenter(kind, INDENTER_SIZES[kind], seed=int(rng.integers(2**31)))
            _, result = simulate_press(config, indenter, plan, reference, progress=bar.update)
            images = [render_rgbd(camera, x, triangles, texcoords, texture) for x in result.vertices]
            name = f"sim-{kind}-{k}"
            parameters = {"config": config.to_dict(), "indenter": indenter.__dict__,
                          "plan": {**plan.__dict__, "slide": list(plan.slide), "steps": list(plan.steps)},
                          "seed": seed, "camera": {"width": width, "height": height}}
            write_recording(staging / name, [c for c, _ in images], [d for _, d in images], result, reference,
                            camera, description,
                            {"triangles": triangles, "rim": rim, "texcoords": texcoords}, parameters)
            deflection = np.linalg.norm(result.vertices - reference.vertices, axis=2).max(1)
            peak = int(np.argmax(np.linalg.norm(result.net_wrench[:, :3], axis=1)))
            summaries.append({
                "name": name, "frames": len(result.t),
                "peak_force_n": float(np.linalg.norm(result.net_wrench[peak, :3])),
                "peak_shear_n": float(np.abs(result.net_wrench[:, :2]).max()),
                "pressure_rise_pa": float(result.pressure.max() - reference.pressure),
                "penetration_m": float(result.penetration.max()),
                "deflection_m": float(deflection.max()),
            })
    return summaries, description


def add_simulate_bubble_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the options of ``tars simulate bubble`` to ``parser``."""
    from tactile.sim.bubble import INDENTER_KINDS

    parser.add_argument("--out", default="out/sim-bubble", help="output directory (default: out/sim-bubble)")
    parser.add_argument("--presses", type=int, default=3, help="presses per indenter (default: 3)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    parser.add_argument("--width", type=int, default=320, help="image width, px (default: 320)")
    parser.add_argument("--height", type=int, default=240, help="image height, px (default: 240)")
    parser.add_argument("--indenters", nargs="+", default=list(INDENTER_KINDS), choices=INDENTER_KINDS,
                        help="indenter kinds (default: all)")
    parser.add_argument("--frame-every", type=int, default=20,
                        help="1 ms simulation steps per recorded frame (default: 20)")
    parser.add_argument("--sensor-json", default=None,
                        help="also write the sensor description here (default: OUT/sim-bubble.json)")
    return parser


def run_simulate_bubble(args: argparse.Namespace) -> int:
    """Run ``tars simulate bubble`` with parsed ``args``; prints a summary table, returns 0."""
    summaries = simulate_recordings(args.out, presses=args.presses, seed=args.seed, width=args.width,
                                    height=args.height, indenters=tuple(args.indenters),
                                    frame_every=args.frame_every, sensor_json=args.sensor_json)
    print(f"{'recording':<18} {'frames':>6} {'|F| N':>7} {'shear N':>8} {'dp Pa':>7} "
          f"{'pen mm':>7} {'defl mm':>8}")
    for s in summaries:
        print(f"{s['name']:<18} {s['frames']:>6} {s['peak_force_n']:>7.3f} {s['peak_shear_n']:>8.3f} "
              f"{s['pressure_rise_pa']:>7.1f} {1e3 * s['penetration_m']:>7.3f} {1e3 * s['deflection_m']:>8.2f}")
    worst = max(s["penetration_m"] / s["deflection_m"] for s in summaries)
    print(f"{len(summaries)} recordings in {args.out}; worst penetration / deflection = {worst:.1%}")
    return 0

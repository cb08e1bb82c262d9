"""What the GelSight tactile source costs per environment step, against the ray-cast oracle.

Times ``env.step`` of ``tars/Lift-v0`` in full observation mode with ``tactile_source="oracle"``
and ``"gelsight"`` over the same scripted episodes (each task's scripted controller, resets not
timed), one thread for torch, OpenCV and BLAS. Steps split into those where a pad touches the
object (the GelSight source renders and reads its image) and those where none does (it reads
the pads' references, nothing rendered). Then, at every touching step of the GelSight episodes,
one pad's reading is taken apart: ray casting and the simulator's wrench (as the oracle does),
the gel law's indentation under that force (`tactile.sim.gel_law`), rendering, contact extraction (marker closing and gel height, mask, points) and the CNN with
the adjustment.

Run: ``python bench/gelsight_sensing_cost.py [--episodes 3] [--seed 0]``.
"""

import argparse
import os
import time

import common  # first: single-threaded BLAS before numpy loads
import cv2
import gymnasium as gym
import numpy as np
import torch

from policy.envs import env_id, scripted_policy
from tactile.gelsight.contact import contact_mask, mask_points, prepare_pair
from tactile.gelsight.optics import render

SOURCES = ("oracle", "gelsight")
PARTS = ("rays and wrench", "gel law", "render", "extraction", "CNN and adjustment")


def _ms(function, *args) -> tuple[float, object]:
    """(wall time in ms, result) of ``function(*args)``."""
    start = time.perf_counter()
    result = function(*args)
    return 1e3 * (time.perf_counter() - start), result


def pad_parts(task, index: int, rng: np.random.Generator) -> list[float]:
    """ms of each of ``PARTS`` for pad ``index``'s GelSight reading at the current state, the
    same calls `GelSightSensing.read` makes through `GelSightPipeline.read`."""
    sensing, pad, data = task._gelsight, task.pads[index], task.data
    pipeline, reference = sensing.pipeline, sensing.references[index]
    rays, (depths, load) = _ms(lambda: (pad.surface_depths(data), pad.wrench(data)))
    law, height = _ms(sensing.shown_indentation, index, depths, load)
    rendering, image = _ms(lambda: render(height, load, pad.config.geometry, sensing.optics, rng))

    def extract():
        prepared = prepare_pair(image, reference, pipeline.contact)
        mask = contact_mask(image, reference, pipeline.geometry, pipeline.contact, prepared)
        return prepared, mask_points(mask, pipeline.geometry, pipeline.num_points, rng)

    extraction, (prepared, _) = _ms(extract)
    cnn, _ = _ms(lambda: pipeline.adjustment.apply(
        pipeline.model.predict(image[None], reference[None], binned_heights=prepared.binned_height[None])[0]))
    return [rays, law, rendering, extraction, cnn]


def run(source: str, episodes: int, seed: int, parts: list | None = None) -> tuple[list, list]:
    """Step times (ms) of touching and untouched steps over ``episodes`` scripted episodes from
    ``seed``; with ``parts`` (GelSight only), each touching pad's ``pad_parts`` are appended."""
    env = gym.make(env_id("Lift"), tactile_source=source)
    task, policy = env.unwrapped, scripted_policy(env)
    touching, untouched = [], []
    rng = np.random.default_rng(seed)
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        done = False
        while not done:
            ms, (obs, _, terminated, truncated, _) = _ms(env.step, policy(obs))
            done = terminated or truncated
            # the pads with a MuJoCo contact: those the GelSight source renders (`TarsEnv._read_pad`)
            pads = [i for i, body in enumerate(task._pad_bodies) if np.any(task._contact_bodies() == body)]
            (touching if pads else untouched).append(ms)
            if parts is not None:
                parts.extend(pad_parts(task, i, rng) for i in pads)
    return touching, untouched


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3, help="scripted Lift episodes per source")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    print(common.machine_line())
    print(f"threads: {os.cpu_count()} logical CPUs, {len(os.sched_getaffinity(0))} usable; torch "
          f"{torch.get_num_threads()}, OpenCV {cv2.getNumThreads()}; load average "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"tars/Lift-v0, full observations, {args.episodes} scripted episodes from seed {args.seed}; "
          "median ms per env.step (steps)")
    parts: list = []
    for source in SOURCES:
        touching, untouched = run(source, args.episodes, args.seed, parts if source == "gelsight" else None)
        every = touching + untouched
        print(f"  {source:<9} all {np.median(every):7.2f} ({len(every)})   a pad touching "
              f"{np.median(touching):7.2f} ({len(touching)})   none touching {np.median(untouched):6.2f} "
              f"({len(untouched)})   mean {np.mean(every):6.2f}")
    table = np.array(parts)  # (touching pad readings, len(PARTS)) ms
    print(f"GelSight reading of one touching pad, median ms over {len(table)} readings:")
    for name, column in zip(PARTS, table.T):
        print(f"  {name:<20}{np.median(column):7.2f}")
    print(f"  {'sum of medians':<20}{np.median(table, axis=0).sum():7.2f}")


if __name__ == "__main__":
    main()

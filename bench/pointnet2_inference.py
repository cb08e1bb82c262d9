"""PointNet++ segmenter (the VTA network's backbone): CPU time per forward pass on one thread.

Target: one 640-point cloud (512 camera + 128 tactile points) well under 10 ms with the default
`PointNet2Config`. Also printed: one 2048-point cloud, the farthest-point sampling alone (the
sequential part), and a training step (forward + loss + backward, no optimiser step) on a batch of
16 640-point clouds.

Each figure is the median over the timed runs after warm-up runs. Wall time and the calling
thread's CPU time are both printed: on a shared machine the wall time includes time the thread
spent waiting for a core, its CPU time does not (it still includes any slowdown from sharing
caches with other processes; the load average is printed for that reason).

Run: ``python bench/pointnet2_inference.py`` (``--repeats 200`` for steadier medians).
"""

import argparse
import os
import sys
import time
from functools import partial
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine_line  # noqa: E402  (sets single-threaded BLAS before numpy/torch load)

import numpy as np  # noqa: E402
import torch  # noqa: E402

from policy.networks.pointnet2 import PointNet2Config, PointNet2Segmenter, farthest_point_sample  # noqa: E402

TARGET_MS = 10.0  # one 640-point cloud, one thread
TACTILE_POINTS = 128  # appended to the 512 camera points in the VTA input


def timed(function, repeats: int, warmup: int) -> dict:
    """Median wall and thread-CPU milliseconds of ``function()`` over ``repeats`` calls, and the fastest wall."""
    for _ in range(warmup):
        function()
    wall, cpu = [], []
    for _ in range(repeats):
        start_wall, start_cpu = time.perf_counter(), time.thread_time()
        function()
        wall.append(time.perf_counter() - start_wall)
        cpu.append(time.thread_time() - start_cpu)
    return {"wall": 1e3 * float(np.median(wall)), "cpu": 1e3 * float(np.median(cpu)), "min": 1e3 * min(wall)}


def cloud(batch: int, n: int, generator: torch.Generator) -> torch.Tensor:
    """(batch, n, 3) float32 points of a box-shaped object's surface in [-1, 1]^3 (a normalised scene)."""
    points = torch.rand(batch, n, 3, generator=generator) * 2 - 1
    face = torch.randint(0, 3, (batch, n), generator=generator)
    side = torch.randint(0, 2, (batch, n), generator=generator).float() * 2 - 1
    return points.scatter(2, face[..., None], side[..., None])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=100, help="timed runs per figure (>= 50)")
    parser.add_argument("--warmup", type=int, default=10, help="untimed runs before them")
    args = parser.parse_args()
    if args.repeats < 50:
        parser.error("--repeats: at least 50")
    torch.set_num_threads(1)
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(0)
    config = PointNet2Config()
    model = PointNet2Segmenter(in_features=1, config=config)  # one feature: tactile point or not
    print(machine_line())
    print(f"torch {torch.__version__}, torch threads={torch.get_num_threads()}, "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"config: {config}; {sum(p.numel() for p in model.parameters())} parameters")

    def inputs(batch, n):
        xyz = cloud(batch, n, generator)
        features = torch.zeros(batch, n, 1)
        features[:, -TACTILE_POINTS:] = 1.0
        return xyz, features

    rows = []
    model.eval()
    with torch.inference_mode():
        for n in (512 + TACTILE_POINTS, 2048):
            xyz, features = inputs(1, n)
            rows.append((f"forward, 1 cloud x {n} points",
                         timed(partial(model, xyz, features), args.repeats, args.warmup)))
            rows.append((f"  of which farthest-point sampling ({config.centroids[0]} picks)",
                         timed(partial(farthest_point_sample, xyz, config.centroids[0]), args.repeats, args.warmup)))
    model.train()
    xyz, features = inputs(16, 512 + TACTILE_POINTS)
    labels = (xyz.norm(dim=2) < 1.2).float()

    def training_step():
        loss = torch.nn.functional.binary_cross_entropy_with_logits(model(xyz, features), labels)
        model.zero_grad(set_to_none=True)
        loss.backward()

    rows.append(("training step (forward + backward), batch 16 x 640 points",
                 timed(training_step, max(50, args.repeats // 2), max(3, args.warmup // 2))))

    print(f"{'':62s} {'median wall':>12s} {'median CPU':>11s} {'fastest':>9s}")
    for name, figures in rows:
        print(f"{name:62s} {figures['wall']:9.2f} ms {figures['cpu']:8.2f} ms {figures['min']:6.2f} ms")
    single = rows[0][1]["cpu"]
    print(f"640-point forward: {single:.2f} ms CPU, target < {TARGET_MS:.0f} ms: "
          f"{'met' if single < TARGET_MS else 'NOT met'}")


if __name__ == "__main__":
    main()

"""What one DAgger update of the student costs, at the CPU and the paper's point counts, on a device.

Run: ``.venv/bin/python bench/student_training_step.py [--device cpu|cuda] [--points 640 8192]
[--batch 32 64] [--steps 20]`` (CPU, one thread: over 5 minutes for the defaults, from its own figures of 4.1 and 10.6 s a step at 8192 points; on a GPU, seconds).

For each point count, eight real observations (a scripted Lift episode in full mode with the
student's cloud, `policy.student.inputs.student_cloud`) are tiled into batches of ``--batch``
samples, and the update `policy.learn.dagger._update` makes (the VTP's forward pass, the
mixture's negative log-likelihood, backward, gradient clipping, an Adam step) is timed on
``--device`` after two warm-up steps; on CUDA each step is synchronised. Beside it, the VTA's
(PointNet++) inference on one cloud, which collection pays once per step. Prints the median ms
of each, with the device, threads and torch version. The networks are freshly initialised at the
shipped sizes (time does not depend on the weights).
"""

import argparse
import os
import time

import common  # noqa: F401  (first: single-threaded BLAS before numpy loads)
import numpy as np
import torch

from policy.learn.dagger import StudentConfig, _update
from policy.networks.vtp import VTPNetwork
from policy.policies import ScriptedPolicy
from policy.rollout.episodes import make_env, run_episode
from policy.student.affordance import AffordanceModel
from policy.student.inputs import student_cloud, student_inputs

DISTINCT = 8  # observations tiled into a batch


def observed_rows(points: int) -> list[dict]:
    """``DISTINCT`` student inputs at ``points`` points, spread over a scripted Lift episode."""
    env = make_env("Lift", "full", cloud=student_cloud(points))
    kept = []
    run_episode(env, ScriptedPolicy(env.unwrapped), 0, "Lift", "scripted", observe=kept.append)
    frames = [kept[k] for k in np.linspace(0, len(kept) - 1, DISTINCT).round().astype(int)]
    return [student_inputs(frame) for frame in frames]


def batch_of(rows: list[dict], size: int, device: str) -> dict:
    """A batch of ``size`` samples (dict of tensors on ``device``), the ``rows`` tiled."""
    batch = {key: torch.as_tensor(np.stack([rows[i % len(rows)][key] for i in range(size)])).to(device)
             for key in rows[0]}
    batch["actions"] = torch.zeros(size, 5, device=device).uniform_(-1, 1)
    return batch


def median_ms(step, repeats: int, device: str) -> float:
    times = []
    for k in range(repeats + 2):
        if device == "cuda":
            torch.cuda.synchronize()
        start = time.perf_counter()
        step()
        if device == "cuda":
            torch.cuda.synchronize()
        if k >= 2:  # warm-up
            times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    parser.add_argument("--points", type=int, nargs="+", default=[640, 8192])
    parser.add_argument("--batch", type=int, nargs="+", default=[32, 64])
    parser.add_argument("--steps", type=int, default=20, help="timed steps per configuration")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    args = parser.parse_args()
    if args.device == "cuda" and not torch.cuda.is_available():
        raise SystemExit("device: cuda asked for, but torch sees no CUDA device")
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    name = torch.cuda.get_device_name() if args.device == "cuda" else f"CPU, {os.cpu_count()} logical cores"
    print(common.machine_line())
    print(f"device: {name}; torch {torch.__version__}, {torch.get_num_threads()} CPU threads")
    print("| points | batch | DAgger update (ms) | VTA inference on one cloud (ms) |")
    print("|---|---|---|---|")
    for points in args.points:
        config = StudentConfig(points=points)
        network = VTPNetwork(config.network_config()).to(args.device)
        optimiser = torch.optim.Adam(network.parameters(), lr=config.learning_rate)
        vta = AffordanceModel("hindsight")
        vta.network.to(args.device).eval()
        rows = observed_rows(points)
        for size in args.batch:
            batch = batch_of(rows, size, args.device)
            update = median_ms(lambda: _update(network, optimiser, batch), args.steps, args.device)
            cloud = {key: value[:1] for key, value in batch.items()}
            with torch.no_grad():
                affordance = median_ms(lambda: vta.logits(cloud["points"], cloud["features"][..., 1:].flip(-1),
                                                          cloud["mask"]), args.steps, args.device)
            print(f"| {points} | {size} | {update:.1f} | {affordance:.1f} |", flush=True)


if __name__ == "__main__":
    main()

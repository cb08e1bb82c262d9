"""An experiment on PickPlace's DS drop: teach the student's encoder to give the sparse cloud the code
the shipped encoder gives the full cloud, the MLP and the heads frozen.

Run: ``.venv/bin/python bench/ds_code_consistency.py OUT [--init DIR] [--samples 15000]
[--updates 4000] [--seed 7]`` (about 25 minutes on one core), then ``tars evaluate policy --task PickPlace
--policy OUT --episodes 100 --seed 0 [--downsample 4]``. Not a training command: no resume, no
checkpoint; it writes a student folder that nothing ships.

1. Collects ``--samples`` steps of the student in ``--init`` (default: the shipped one) on
   PickPlace collection seeds from ``--episode-offset``: every step's inputs on the full cloud and
   on the DS test's 4x sparser cloud (`policy.student.inputs.thinned_observation`, the VTA run on
   each). The student acts on the full cloud in odd episodes and on the sparse one in even ones,
   so the states a DS student reaches are among them.
2. The targets: the shipped student's encoder on the full inputs, frozen.
3. Trains only the encoder (Adam, ``--lr``, batches of ``--batch``): the mean squared distance of
   its codes of the sparse and of the full inputs to the targets, over the targets' mean
   variance. Everything after the code (the auxiliary head, the MLP, the mixture) is the shipped
   student's, so a code that matches means an action that matches.
4. Prints the sparse code's error before and after, and writes ``OUT`` (the shipped folder's
   config, reference and VTA, these weights).
"""

import argparse
import shutil
import sys
import time
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SHIPPED = ROOT / "data" / "policies" / "PickPlace" / "student"


def collect(student, samples: int, episode_offset: int, rng) -> tuple[list, list]:
    """``samples`` steps' network inputs on the full and on the sparse cloud."""
    from policy import seeds as seed_ranges
    from policy.rollout.episodes import make_env
    from policy.student.inputs import DS_FACTOR, student_cloud, thinned_observation

    env = make_env("PickPlace", "full", cloud=student_cloud(student.info["points"]))
    full, sparse, episode, over, on_sparse, observation = [], [], 0, True, False, None
    while len(full) < samples:
        if over:
            observation, _ = env.reset(seed=seed_ranges.STUDENT_COLLECTION + episode_offset + episode)
            episode += 1
            on_sparse = episode % 2 == 0
        full.append(student.inputs(observation))
        sparse.append(student.inputs(thinned_observation(observation, DS_FACTOR, rng)))
        observation, _, terminated, truncated, _ = env.step(student.act(sparse[-1] if on_sparse else full[-1]))
        over = terminated or truncated
    env.close()
    return full, sparse


def main() -> None:
    import torch

    from policy.student.student import StudentPolicy

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", type=Path, help="the student folder to write")
    parser.add_argument("--init", type=Path, default=SHIPPED, help="the student to start from and collect with")
    parser.add_argument("--samples", type=int, default=15000)
    parser.add_argument("--updates", type=int, default=4000)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--lr", type=float, default=1e-4)
    parser.add_argument("--episode-offset", type=int, default=3_500_000,
                        help="first collection episode, within policy.seeds.STUDENT_COLLECTION's block")
    parser.add_argument("--seed", type=int, default=7, help="seeds the thinning and the batches")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rng = np.random.default_rng(args.seed)
    frozen = StudentPolicy(SHIPPED).network.eval()
    student = StudentPolicy(args.init)

    start = time.perf_counter()
    full, sparse = collect(student, args.samples, args.episode_offset, rng)
    print(common.machine_line())
    print(f"collected {len(full)} steps in {time.perf_counter() - start:.0f} s", flush=True)
    data = {name: {key: torch.as_tensor(np.stack([r[key] for r in rows]).astype(bool if key == "mask" else np.float32))
                   for key in ("points", "features", "mask")}
            for name, rows in (("full", full), ("sparse", sparse))}
    with torch.no_grad():
        target = torch.cat([frozen.encoder(*(data["full"][key][k:k + 256] for key in ("points", "features", "mask")))
                            for k in range(0, len(full), 256)])
    scale = target.var(0).mean()

    def sparse_error(encoder) -> float:
        with torch.no_grad():
            code = encoder(*(data["sparse"][key][:512] for key in ("points", "features", "mask")))
            return float((code - target[:512]).square().mean() / scale)

    network = student.network
    for parameter in network.parameters():
        parameter.requires_grad_(False)
    for parameter in network.encoder.parameters():
        parameter.requires_grad_(True)
    optimiser = torch.optim.Adam(network.encoder.parameters(), lr=args.lr)
    before = sparse_error(frozen.encoder)
    network.train()
    losses, start = [], time.perf_counter()
    for update in range(args.updates):
        rows = torch.as_tensor(rng.integers(0, len(full), size=args.batch))
        loss = sum((network.encoder(*(data[name][key][rows] for key in ("points", "features", "mask")))
                    - target[rows]).square().mean() / scale for name in ("full", "sparse"))
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses.append(loss.item())
        if (update + 1) % 500 == 0:
            print(f"update {update + 1}: loss {np.mean(losses[-500:]):.4f} ({time.perf_counter() - start:.0f} s)",
                  flush=True)
    network.eval()
    print(f"the sparse cloud's code error (the first 512 steps at most, over the code's variance): "
          f"the shipped encoder {before:.4f}, this one {sparse_error(network.encoder):.4f}")
    args.out.mkdir(parents=True, exist_ok=True)
    for name in ("config.json", "reference.json"):
        shutil.copyfile(SHIPPED / name, args.out / name)
    if not (args.out / "vta").exists():
        shutil.copytree(SHIPPED / "vta", args.out / "vta")
    torch.save(network.state_dict(), args.out / "student.pt")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

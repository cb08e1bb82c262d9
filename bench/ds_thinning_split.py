"""Which half of the DS test's sparser cloud costs a student its success: the camera rows or the
tactile slots?

Run: ``.venv/bin/python bench/ds_thinning_split.py [--policy data/policies/PickPlace/student]
[--episodes 100] [--part camera|tactile|both]`` (a Pick and Place student episode takes 2-3 s on
one core; 100 episodes about 4 minutes).

The student acts on its full cloud's environment (evaluation seeds 0, 1, ...; its most likely
component's mean), but every step's cloud is first thinned to the rows a 4x downsampled cloud
holds (`policy.student.inputs.downsampled_mask`), in one part only: ``camera`` keeps every tactile
slot and a quarter of the camera rows, ``tactile`` every camera row and a quarter of each pad's
slots' worth of contacts, ``both`` is the DS test's cloud in distribution (`tars evaluate policy
--downsample 4`). The thinning's draws are seeded per episode (``THINNING_SEED + seed``), so a
run repeats. Prints each episode's outcome and the success count.
"""

import argparse
import sys
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

THINNING_SEED = 1000
PARTS = ("camera", "tactile", "both")


def main() -> None:
    import torch

    from policy.rollout.episodes import make_env, run_episode
    from policy.student.inputs import DS_FACTOR, TACTILE_SLOTS, downsampled_mask
    from policy.student.student import StudentPolicy, read_student_config, student_environment

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", default=str(ROOT / "data" / "policies" / "PickPlace" / "student"),
                        help="a student folder")
    parser.add_argument("--episodes", type=int, default=100, help="episodes, on evaluation seeds 0, 1, ...")
    parser.add_argument("--part", choices=PARTS, default="camera", help="which rows are thinned")
    args = parser.parse_args()
    torch.set_num_threads(1)
    student = StudentPolicy(args.policy)
    task = read_student_config(args.policy)["task"]
    mode, env_options = student_environment(args.policy)
    env = make_env(task, mode, **env_options)
    thinning = {"rng": None}

    def thinned_policy(observation: dict) -> np.ndarray:
        mask = np.asarray(observation["cloud_mask"], dtype=bool)
        kept = downsampled_mask(mask, DS_FACTOR, thinning["rng"])
        camera = mask.shape[-1] - TACTILE_SLOTS
        if args.part == "camera":
            kept[camera:] = mask[camera:]
        elif args.part == "tactile":
            kept[:camera] = mask[:camera]
        return student({**observation, "cloud_mask": kept.astype(np.int8)})

    successes = 0
    for seed in range(args.episodes):
        thinning["rng"] = np.random.default_rng(THINNING_SEED + seed)
        episode = run_episode(env, thinned_policy, seed, task, args.policy)
        successes += episode.success
        print(f"seed {seed}: {'success' if episode.success else 'failure'} after {episode.length} steps", flush=True)
    env.close()
    print(common.machine_line())
    print(f"{task}, {args.policy}, {args.part} rows thinned {DS_FACTOR}x: {successes}/{args.episodes} successes "
          f"(seeds 0-{args.episodes - 1})")


if __name__ == "__main__":
    main()

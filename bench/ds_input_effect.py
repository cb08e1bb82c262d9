"""What the DS test's 4x sparser cloud changes in a student's action: the points, or the affordance?

Run: ``.venv/bin/python bench/ds_input_effect.py [--policy data/policies/PickPlace/student]
[--episodes 6]`` (about a minute per episode on one core).

The student acts alone on its full cloud (its most likely component's mean, evaluation seeds 0,
1, ...). At every step the same observation is also thinned to the rows a 4x downsampled cloud
holds (`policy.student.inputs.thinned_observation`, several draws a step) and the student's action
is recomputed two ways:

- *DS*: the VTA reads the thinned cloud too, as in the DS test (`tars evaluate policy
  --downsample 4`);
- *DS, full-cloud affordance*: the VTA's affordance of the full cloud, kept on the thinned rows.
  This is what `tars train student --downsample-share` trains on (the replay holds the full
  cloud's affordance).

Printed: the median and 90th percentile of the distance between each thinned action and the
full one (the action is a normalised (ACTION_DIM,) vector in [-1, 1], `policy.envs.control`); the VTA's affordance on the kept
camera rows, thinned against full (mean absolute difference, correlation over all rows of all
steps, share above 0.5); and, for a
student with an auxiliary head, the x-y error of its object and goal estimates for each input
(cm). A student without a VTA has no affordance to compare: it gets the DS row alone. Students that
do not read the pads (`touch` False, the vision-only rows of the tables) are refused.
"""

import argparse
import sys
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DRAWS = 4  # thinned clouds per step


def main() -> None:
    import torch

    from policy.rollout.episodes import make_env
    from policy.student.inputs import DS_FACTOR, POINT_SCALE, auxiliary_targets, student_inputs, thinned_observation
    from policy.student.student import StudentPolicy, read_student_config, student_environment

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default=str(ROOT / "data" / "policies" / "PickPlace" / "student"))
    parser.add_argument("--episodes", type=int, default=6, help="episodes, on evaluation seeds 0, 1, ...")
    args = parser.parse_args()
    torch.set_num_threads(1)
    policy = StudentPolicy(args.policy)
    if not policy.touch:
        raise SystemExit(f"--policy: {args.policy} is a vision-only student; this bench thins the cloud it reads with touch")
    network, vta = policy.network, policy.vta
    auxiliary = bool(network.config.auxiliary_outputs)
    task = read_student_config(args.policy)["task"]
    mode, env_options = student_environment(args.policy)
    env = make_env(task, mode, **env_options)
    rng = np.random.default_rng(0)
    variants = ("full", "DS") if vta is None else ("full", "DS", "DS, full-cloud affordance")
    moved = {name: [] for name in variants[1:]}
    estimate_cm = {name: [] for name in variants}
    thinned_affordance, full_affordance = [], []  # per thinning, the kept camera rows'

    def forward(inputs: dict) -> tuple[np.ndarray, np.ndarray | None]:
        """The student's action and, with an auxiliary head, its (AUXILIARY_DIM,) estimate."""
        if not auxiliary:
            return policy.act(inputs), None
        batch = {key: torch.as_tensor(np.asarray(value)[None]) for key, value in inputs.items()}
        with torch.no_grad():
            code = network.encoder(batch["points"].float(), batch["features"].float(), batch["mask"].bool())
        return policy.act(inputs), network.auxiliary(code)[0].numpy()

    def estimate_error(estimate: np.ndarray, target: np.ndarray) -> tuple[float, float]:
        error = (estimate - target) * POINT_SCALE * 100
        return float(np.linalg.norm(error[:2])), float(np.linalg.norm(error[3:5]))

    successes = 0
    for seed in range(args.episodes):
        observation, _ = env.reset(seed=seed)
        over, steps = False, 0
        while not over:
            affordance = None if vta is None else vta.predict(observation)
            inputs = student_inputs(observation, affordance, policy.modality_flags)
            action, estimate = forward(inputs)
            target = auxiliary_targets(observation) if auxiliary else None
            if auxiliary:
                estimate_cm["full"].append(estimate_error(estimate, target))
            camera = np.asarray(observation["cloud_features"])[:, 0] > 0
            for _ in range(DRAWS):
                thinned = thinned_observation(observation, DS_FACTOR, rng)
                kept = thinned["cloud_mask"].astype(bool)
                own = None if vta is None else vta.predict(thinned)
                kept_full = None if vta is None else affordance * kept
                for name, chosen in zip(variants[1:], (own, kept_full)):
                    ds_action, ds_estimate = forward(student_inputs(thinned, chosen, policy.modality_flags))
                    moved[name].append(np.linalg.norm(ds_action - action))
                    if auxiliary:
                        estimate_cm[name].append(estimate_error(ds_estimate, target))
                if vta is not None:
                    rows = kept & camera
                    thinned_affordance.append(own[rows])
                    full_affordance.append(affordance[rows])
            observation, _, terminated, truncated, info = env.step(action)
            over, steps = terminated or truncated, steps + 1
        successes += bool(info["is_success"])
        print(f"seed {seed}: {'success' if info['is_success'] else 'failure'} after {steps} steps", flush=True)
    print(common.machine_line())
    print(f"{task}, {args.policy}: {successes}/{args.episodes} successes on the full cloud; {DRAWS} thinnings a step")
    for name, values in moved.items():
        print(f"  action distance to the full cloud's, {name:<26} median {np.median(values):.3f}, "
              f"90th percentile {np.percentile(values, 90):.3f}")
    if thinned_affordance:
        thinned, full = np.concatenate(thinned_affordance), np.concatenate(full_affordance)
        print(f"  VTA affordance on the kept camera rows ({len(full)} over all steps), thinned against full: "
              f"mean abs difference {np.mean(np.abs(thinned - full)):.3f}, correlation {np.corrcoef(thinned, full)[0, 1]:.2f}, "
              f"rows above 0.5: {np.mean(thinned > 0.5):.1%} against {np.mean(full > 0.5):.1%}")
    if auxiliary:
        for name, values in estimate_cm.items():
            values = np.asarray(values)
            print(f"  x-y estimate error, {name:<26} object {np.median(values[:, 0]):.1f} cm, "
                  f"goal {np.median(values[:, 1]):.1f} cm (medians)")


if __name__ == "__main__":
    main()

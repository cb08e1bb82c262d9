"""How well a student with an auxiliary head knows where the object and the goal are, along its
own episodes.

Run: ``.venv/bin/python bench/student_estimate_error.py [--policy data/policies/PickPlace/student]
[--episodes 6]`` (about a minute on one core).

The student acts alone (its most likely component's mean) on evaluation seeds 0, 1, ...; at every
step its auxiliary head's output, computed from the cloud, is compared with the privileged
positions it was trained on (`policy.student.inputs.auxiliary_targets`: object - TCP and goal -
TCP). Prints the x-y error's median and 90th percentile in cm, over all steps and over the
successful and failed episodes apart. The goal does not move within an episode, so the bench
also scores the running median of the goal estimates seen so far in the episode (in the world
frame): what a student that remembered its estimate would know. `bench/cloud_goal_probe.py` is
the reference: what the same encoder reaches when trained for the goal alone.
"""

import argparse
import sys
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    import torch

    from policy.envs.base import STATE
    from policy.rollout.episodes import make_env
    from policy.student.inputs import POINT_SCALE, auxiliary_targets
    from policy.student.student import StudentPolicy, read_student_config, student_environment

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", default=str(ROOT / "data" / "policies" / "PickPlace" / "student"),
                        help="a student folder whose network has an auxiliary head")
    parser.add_argument("--episodes", type=int, default=6, help="episodes, on evaluation seeds 0, 1, ...")
    args = parser.parse_args()
    torch.set_num_threads(1)
    policy = StudentPolicy(args.policy)
    network = policy.network
    if not network.config.auxiliary_outputs:
        raise SystemExit(f"--policy: {args.policy} has no auxiliary head (trained without --auxiliary-weight)")
    task = read_student_config(args.policy)["task"]
    mode, env_options = student_environment(args.policy)
    env = make_env(task, mode, **env_options)
    errors = {"object": [], "goal": [], "goal, running median": []}
    succeeded = []
    for seed in range(args.episodes):
        observation, _ = env.reset(seed=seed)
        steps, goals_seen, over = [], [], False
        while not over:
            inputs = policy.inputs(observation)
            batch = {key: torch.as_tensor(np.asarray(value)[None]) for key, value in inputs.items()}
            with torch.no_grad():
                code = network.encoder(batch["points"].float(), batch["features"].float(), batch["mask"].bool())
                estimate = network.auxiliary(code)[0].numpy()
            target = auxiliary_targets(observation)
            error_cm = (estimate - target) * POINT_SCALE * 100
            tcp = np.asarray(observation["proprio"])[STATE["tcp_pos"]]
            goals_seen.append(estimate[3:6] * POINT_SCALE + tcp)
            remembered_cm = (np.median(goals_seen, axis=0) - (target[3:6] * POINT_SCALE + tcp)) * 100
            steps.append((np.linalg.norm(error_cm[:2]), np.linalg.norm(error_cm[3:5]), np.linalg.norm(remembered_cm[:2])))
            observation, _, terminated, truncated, info = env.step(policy.act(inputs))
            over = terminated or truncated
        succeeded.append(bool(info["is_success"]))
        for name, column in zip(errors, np.array(steps).T):
            errors[name].append(column)
        print(f"seed {seed}: {'success' if succeeded[-1] else 'failure'} after {len(steps)} steps", flush=True)
    print(common.machine_line())
    print(f"{task}, {args.policy}: x-y error of the auxiliary head's estimate, cm (median / 90th percentile)")
    for name, per_episode in errors.items():
        line = f"  {name:<20}"
        for label, keep in (("all", [True] * len(succeeded)), ("successes", succeeded),
                            ("failures", [not s for s in succeeded])):
            chosen = [e for e, k in zip(per_episode, keep) if k]
            if chosen:
                values = np.concatenate(chosen)
                line += f" | {label} {np.median(values):.1f} / {np.percentile(values, 90):.1f}"
        print(line)


if __name__ == "__main__":
    main()

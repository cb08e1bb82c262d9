"""Does the student's cloud say where the goal is? A probe: the VTP encoder regresses goal - TCP.

Run: ``.venv/bin/python bench/cloud_goal_probe.py [--task PickPlace] [--episodes 60] [--steps 2000]``
(about 4 minutes on one core).

The shipped teacher runs ``--episodes`` episodes in full observation mode with the student's
640-point cloud (`policy.student.inputs.student_cloud`); every third step's network inputs are
kept with the goal's position relative to the TCP (x, y; privileged). A fresh
`policy.networks.vtp.PointNetEncoder` and a linear head are trained on the first 80% of the
episodes (Adam, batch 32, mean squared error) and the distance between the predicted and the
true goal offset is printed on the held-out episodes (median and 90th percentile, mm) every
500 steps. A student must place within 3 cm of the goal in Pick and Place: if the probe finds the
goal much more precisely, the cloud carries what the student needs and a failing student fails
in what it learnt, not in what it sees.
"""

import argparse

import common  # noqa: F401  (first: single-threaded BLAS before numpy loads)
import numpy as np
import torch

from policy.envs import TASKS
from policy.networks.vtp import PointNetEncoder, VTPConfig
from policy.policies import TeacherPolicy
from policy.rollout.episodes import make_env
from policy.student.inputs import POINT_SCALE, auxiliary_targets, student_cloud, student_inputs
from tactile.commands import shipped_data_dir

FIRST_SEED = 1000  # clear of the student-evaluation seeds
EVERY = 3  # steps between kept frames


def record(task: str, episodes: int) -> tuple[np.ndarray, dict]:
    """Episode index per kept frame (F,) and the frames' tensors: points, features, mask, goal
    offsets (F, 2) in POINT_SCALE units."""
    env = make_env(task, "full", cloud=student_cloud(640))
    teacher = TeacherPolicy(shipped_data_dir() / "policies" / task / "teacher")
    episode_of, rows = [], {"points": [], "features": [], "mask": [], "goal": []}
    for episode in range(episodes):
        observation, _ = env.reset(seed=FIRST_SEED + episode)
        done, step = False, 0
        while not done:
            if step % EVERY == 0:
                inputs = student_inputs(observation)
                for key in ("points", "features", "mask"):
                    rows[key].append(inputs[key])
                rows["goal"].append(auxiliary_targets(observation)[3:5])  # goal - TCP, x and y
                episode_of.append(episode)
            observation, _, terminated, truncated, _ = env.step(teacher(observation))
            done, step = terminated or truncated, step + 1
    return np.array(episode_of), {k: torch.as_tensor(np.stack(v)).float() if k != "mask" else
                                  torch.as_tensor(np.stack(v)) for k, v in rows.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="PickPlace", choices=sorted(TASKS))
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument("--steps", type=int, default=2000)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    print(common.machine_line())
    episode_of, data = record(args.task, args.episodes)
    held_out = episode_of >= int(0.8 * args.episodes)
    train, test = np.flatnonzero(~held_out), np.flatnonzero(held_out)
    print(f"{args.task}: {len(episode_of)} frames from {args.episodes} teacher episodes, {len(test)} held out")
    encoder, head = PointNetEncoder(VTPConfig()), torch.nn.Linear(VTPConfig().latent, 2)
    optimiser = torch.optim.Adam([*encoder.parameters(), *head.parameters()], lr=3e-4)
    rng = np.random.default_rng(0)

    def predict(rows):
        return head(encoder(data["points"][rows], data["features"][rows], data["mask"][rows]))

    for step in range(1, args.steps + 1):
        batch = rng.choice(train, 32)
        loss = (predict(batch) - data["goal"][batch]).square().mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        if step % 500 == 0 or step == args.steps:
            with torch.no_grad():
                error = 1e3 * POINT_SCALE * (predict(test) - data["goal"][test]).norm(dim=1)
            print(f"step {step:5d}: held-out |goal offset error| median {error.median():5.1f} mm, "
                  f"90th percentile {error.quantile(0.9):5.1f} mm", flush=True)


if __name__ == "__main__":
    main()

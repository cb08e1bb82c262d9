"""``tars render``: run a task's scripted controller for one seeded episode and write a strip
of PNG frames (and, with ``--all-frames``, every frame) so a person can see what the robot does."""

from __future__ import annotations

from pathlib import Path


def add_render_arguments(parser) -> None:
    """``tars render --task Lift --seed 0 --out DIR [--frames 8] [--object NAME] [--all-frames]``."""
    from policy.envs import TASKS

    parser.add_argument("--task", choices=sorted(TASKS), required=True, help="which TARS task")
    parser.add_argument("--seed", type=int, default=0, help="episode seed")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--frames", type=int, default=8, help="frames in the strip (>= 2)")
    parser.add_argument("--object", default=None, help="object name for Lift / PickPlace (default: light_bulb)")
    parser.add_argument("--width", type=int, default=240, help="frame width, pixels")
    parser.add_argument("--height", type=int, default=180, help="frame height, pixels")
    parser.add_argument("--all-frames", action="store_true", help="also write every step as frame_NNNN.png")


def run_render(args) -> int:
    """Render one episode; returns 0. Writes ``<out>/<task>_seed<seed>.png``."""
    import gymnasium as gym
    import numpy as np

    from policy.envs import env_id, scripted_policy
    from policy.envs.render import frame_strip, render_scene
    from tactile.files import write_png_atomic

    if args.frames < 2:
        raise ValueError(f"frames: expected at least 2, got {args.frames}")
    if args.width < 16 or args.height < 16:
        raise ValueError(f"width, height: expected at least 16 pixels, got {args.width} x {args.height}")
    kwargs = {"obs_mode": "state"}
    if args.object is not None:
        if args.task not in ("Lift", "PickPlace"):
            raise ValueError(f"object: only Lift and PickPlace take an object, got --task {args.task}")
        kwargs["object_name"] = args.object
    env = gym.make(env_id(args.task), **kwargs)
    policy = scripted_policy(env)
    obs, info = env.reset(seed=args.seed)
    task = env.unwrapped
    frames = [render_scene(task.model, task.data, args.width, args.height)]
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        frames.append(render_scene(task.model, task.data, args.width, args.height))
        done = terminated or truncated
    chosen = np.unique(np.linspace(0, len(frames) - 1, args.frames).round().astype(int))
    strip = frame_strip([frames[i] for i in chosen], [f"step {i}" for i in chosen])
    path = write_png_atomic(Path(args.out) / f"{args.task}_seed{args.seed}.png", strip)
    if args.all_frames:
        for i, frame in enumerate(frames):
            write_png_atomic(Path(args.out) / f"frame_{i:04d}.png", frame)
    outcome = "succeeded" if info["is_success"] else "did not succeed"
    print(f"{args.task} seed {args.seed}: scripted controller {outcome} after {len(frames) - 1} steps")
    print(f"wrote {len(chosen)}-frame strip to {path}")
    return 0

"""Joining the Ray instance that spreads rollouts and table cells over workers."""

import os


def join_ray(address: str) -> None:
    """Connect to the Ray cluster at ``address`` (``"auto"`` or ``host:port``), or start one on
    this machine's cores for ``"local"``; nothing when Ray is already initialised (a caller's own
    ``ray.init``). Local workers run at this process's priority: Ray's default starts them 15
    nice levels lower, so on a shared machine any other process would take their cores
    (``RAY_worker_niceness`` in the environment still wins)."""
    import ray

    if ray.is_initialized():
        return
    if address == "local":
        os.environ.setdefault("RAY_worker_niceness", "0")
    ray.init(address=None if address == "local" else address, include_dashboard=False, log_to_driver=False,
             configure_logging=False)

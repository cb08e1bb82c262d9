"""The local Ray instance (`policy.ray_cluster.join_ray`): its workers keep the caller's priority."""

import os

import pytest

from policy.ray_cluster import join_ray


def test_local_workers_run_at_the_callers_priority(monkeypatch):
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        pytest.skip("a Ray instance is already running in this process")
    monkeypatch.delenv("RAY_worker_niceness", raising=False)
    join_ray("local")
    try:
        # Ray's default would start them 15 levels lower (measured: 15 from a caller at 0).
        assert ray.get(ray.remote(lambda: os.nice(0)).remote()) == os.nice(0)
    finally:
        ray.shutdown()

"""Shared timing helpers for the benchmark scripts (single-threaded BLAS, medians)."""

import os

for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(variable, "1")

import platform  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402


def median_seconds(function, repeats: int, warmup: int = 1) -> float:
    """Median wall time of ``function()`` over ``repeats`` calls, after ``warmup`` calls."""
    for _ in range(warmup):
        function()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def machine_line() -> str:
    """One line naming the machine and the thread settings the figures were taken with."""
    return (f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"python {platform.python_version()}, numpy {np.__version__}, "
            f"BLAS threads={os.environ['OPENBLAS_NUM_THREADS']}")

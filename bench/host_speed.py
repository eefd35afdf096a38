"""The host's speed: a fixed CPU workload timed in the same run as a benchmark's figures.

These machines are shared and differ in speed (one 2-core host ran the same commit's browser
bench 1.7x slower than another). ``bench/report.update_results`` stores ``measure()`` beside
every figure it writes (``host_speed``), so figures from hosts of different speed can be
compared: divide a time by ``workload_s`` (or compare ``workload_s`` first).

The workload: pure-Python arithmetic and dictionary work (what the server's request path
and the learners' bookkeeping do) and a single-threaded float64 matrix product (what the
learners' networks do), each timed as the best of ``repeats`` runs; ``workload_s`` is the
sum of the two bests. The load average at that moment is kept with it.
"""

from __future__ import annotations

import os
import time
from functools import lru_cache
from typing import Any

import numpy as np


def _python_work(n: int = 200_000) -> float:
    started = time.perf_counter()
    table: dict[int, int] = {}
    total = 0
    for i in range(n):
        total += (i * 2654435761) % 97
        table[i % 1024] = total
    assert len(table) == 1024
    return time.perf_counter() - started


def _numpy_work(size: int = 256, rounds: int = 20) -> float:
    rng = np.random.default_rng(0)
    a = rng.standard_normal((size, size))
    b = rng.standard_normal((size, size))
    started = time.perf_counter()
    for _ in range(rounds):
        a = np.tanh(a @ b / size)
    return time.perf_counter() - started


def measure(repeats: int = 3) -> dict[str, Any]:
    """Time the workload (best of ``repeats`` each) and read the load average."""
    try:
        from threadpoolctl import threadpool_limits

        limits: Any = threadpool_limits(limits=1)
    except ImportError:  # one BLAS thread where threadpoolctl is there (pingouin brings it)
        from contextlib import nullcontext

        limits = nullcontext()
    with limits:
        python_s = min(_python_work() for _ in range(repeats))
        numpy_s = min(_numpy_work() for _ in range(repeats))
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = None
    return {
        "workload_s": round(python_s + numpy_s, 4),
        "python_s": round(python_s, 4),
        "numpy_s": round(numpy_s, 4),
        "load_average_1min": None if load is None else round(load, 2),
        "measured_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


@lru_cache(maxsize=1)
def once() -> dict[str, Any]:
    """``measure()`` taken once per process (the benchmark's run)."""
    return measure()

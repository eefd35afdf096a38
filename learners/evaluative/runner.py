"""Where the runs of a sweep execute: in this process, in parallel worker processes, or on Ray.

The interface is one method, ``run(fn, items, on_result, on_progress)``; the Ray backend
(``learners/evaluative/ray_runner.py``: ``ray.remote(fn)`` per item with a CPU request,
``ray.wait`` for results and an actor for progress) takes the pool's place for sweeps on
a cluster (``make_runner(workers, ray_address)``).
"""

from __future__ import annotations

import multiprocessing as mp
import queue as queue_module
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, Protocol, TypeVar

T = TypeVar("T")
R = TypeVar("R")
ProgressSink = Callable[[str, int], None]


class Runner(Protocol):
    """Runs ``fn(item, progress)`` for every item, reporting results as they finish."""

    def run(
        self,
        fn: Callable[[Any, ProgressSink], Any],
        items: Sequence[Any],
        on_result: Callable[[Any, Any], None],
        on_progress: ProgressSink,
    ) -> None:
        """Call ``on_result(item, fn(item, progress))`` per finished item (any order)."""
        ...


class SerialRunner:
    """Runs the items one after the other in this process (tests, one core)."""

    def run(self, fn, items, on_result, on_progress) -> None:
        """One by one."""
        for item in items:
            on_result(item, fn(item, on_progress))


class _QueueSink:
    """Picklable progress sink that forwards (key, steps) to the parent through a queue."""

    def __init__(self, q: Any) -> None:
        self.q = q

    def __call__(self, key: str, steps: int) -> None:
        self.q.put((key, steps))


class ProcessRunner:
    """Runs items in ``workers`` spawned processes (one run per process at a time)."""

    def __init__(self, workers: int) -> None:
        self.workers = max(1, int(workers))

    def run(self, fn, items, on_result, on_progress) -> None:
        """In parallel; progress messages are drained while waiting for results."""
        ctx = mp.get_context("spawn")
        with ctx.Manager() as manager, ProcessPoolExecutor(self.workers, mp_context=ctx) as pool:
            progress_q = manager.Queue()
            sink = _QueueSink(progress_q)
            pending: dict[Future[Any], Any] = {pool.submit(fn, item, sink): item for item in items}
            while pending:
                done, _ = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                _drain(progress_q, on_progress)
                for future in done:
                    on_result(pending.pop(future), future.result())
            _drain(progress_q, on_progress)


def _drain(q: Any, on_progress: ProgressSink) -> None:
    while True:
        try:
            key, steps = q.get_nowait()
        except queue_module.Empty:
            return
        on_progress(key, steps)


LOCAL_RAY = "local"  # ``--ray`` without an address: a local Ray started for the sweep


def make_runner(workers: int, ray_address: str | None = None) -> Runner:
    """Serial for one worker, processes otherwise; Ray tasks when ``ray_address`` is given.

    ray_address: ``"local"`` (start a local Ray) or a cluster's address (``auto``,
    ``HOST:PORT``); None keeps the local pool.
    """
    if ray_address:
        from learners.evaluative.ray_runner import RayRunner

        return RayRunner(None if ray_address == LOCAL_RAY else ray_address)
    return SerialRunner() if workers <= 1 else ProcessRunner(workers)

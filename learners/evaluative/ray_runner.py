"""Runs a sweep's items as Ray tasks: on a local Ray, or on a cluster given its address.

``RayRunner`` has the interface of ``SerialRunner`` and ``ProcessRunner``
(``run(fn, items, on_result, on_progress)``): each item is one Ray task with a CPU request
(``cpus_per_task``, default 1, so Ray places at most one run per core, as the process pool
does); a small actor collects the runs' progress messages, which the driver drains while it
waits (``ray.wait``), so the progress bar moves as it does with the local pool. Results
come back to the driver as the task's return value, in the order they finish.

Files: a run writes its row, log and checkpoints where the local runner does (the sweep's
``out`` folder), so resumption works unchanged on one machine; on a cluster of several
machines ``out`` must be a folder every node sees at the same path (NFS or the like) for
the rows to land beside each other and for a rerun to skip finished runs.

A local Ray runs its workers at niceness 0, like the pool's (Ray's default is 15; start a
cluster's nodes with ``RAY_worker_niceness=0`` for the same). Without an address,
``ray.init`` starts a local Ray on the first ``run`` (a sweep may call
``run`` more than once: DREF's runs before the ef-match runs that read their rate); with an
address (``auto``, ``HOST:PORT`` or ``ray://HOST:10001``) it joins that cluster. Ray stays
up until the process exits (Ray's own exit handler stops it); a Ray already initialised
in this process (a test's cluster) is used as it is.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

# (runner.ProgressSink's shape, not imported: runner.make_runner imports this module)
ProgressSink = Callable[[str, int], None]


class RayNotAvailable(RuntimeError):
    """Ray is not installed or could not start/connect (the message says which and how)."""


def _ray() -> Any:
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - ray is a dependency
        raise RayNotAvailable("Ray is not installed: pip install 'ray==2.60.0'") from exc
    return ray


class _ActorSink:
    """Picklable progress sink: forwards (key, steps) to the collecting actor (no wait)."""

    def __init__(self, actor: Any) -> None:
        self.actor = actor

    def __call__(self, key: str, steps: int) -> None:
        self.actor.report.remote(key, steps)

    def flush(self) -> None:
        """Until the actor has every message sent so far (an actor runs one caller's calls
        in the order they were made, so the answer to a later call means they are in)."""
        _ray().get(self.actor.ping.remote())


class _ProgressLog:
    """Collects progress messages until the driver drains them (a Ray actor)."""

    def __init__(self) -> None:
        self.messages: list[tuple[str, int]] = []

    def report(self, key: str, steps: int) -> None:
        self.messages.append((key, steps))

    def drain(self) -> list[tuple[str, int]]:
        out, self.messages = self.messages, []
        return out

    def ping(self) -> None:
        """Nothing: its answer tells a caller that its earlier messages are in."""


def _call(fn: Callable[[Any, ProgressSink], Any], item: Any, sink: _ActorSink) -> Any:
    """One item's run; its result is returned once its progress messages are in, so the
    driver's drain after the result has the run's last one."""
    result = fn(item, sink)
    sink.flush()
    return result


def init_ray(address: str | None, num_cpus: int | None = None) -> bool:
    """Initialise Ray (local without ``address``); True if this call started it.

    The driver's ``PYTHONPATH`` and working directory travel to the workers of a local Ray
    through their environment (they are forked from this machine's raylet), so the
    project's modules import there as they do here.
    """
    ray = _ray()
    if ray.is_initialized():
        return False
    kwargs: dict[str, Any] = {
        "include_dashboard": False,
        "log_to_driver": False,
        "configure_logging": False,
    }
    if address:
        kwargs["address"] = address
    else:
        kwargs["num_cpus"] = num_cpus or os.cpu_count() or 1
        # Ray starts its workers at niceness 15 by default: on a busy machine they would
        # get a sliver of the CPU the local pool's workers (niceness 0) get
        os.environ.setdefault("RAY_worker_niceness", "0")
        env = {
            k: os.environ[k]
            for k in ("PYTHONPATH", "MUJOCO_GL", "PYOPENGL_PLATFORM")
            if k in os.environ
        }
        kwargs["runtime_env"] = {"env_vars": env} if env else None
    try:
        ray.init(**{k: v for k, v in kwargs.items() if v is not None})
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = f"the Ray cluster at {address}" if address else "a local Ray"
        raise RayNotAvailable(
            f"could not start or join {where}: {exc}. Start a cluster with `ray start --head` "
            "(and `ray start --address HEAD:6379` on the other machines), then pass "
            "--ray auto or --ray HEAD:6379"
        ) from exc
    return True


class RayRunner:
    """Runs each item as a Ray task requesting ``cpus_per_task`` CPUs.

    address: a Ray cluster's address (``auto``, ``HOST:PORT``, ``ray://HOST:10001``); None
        starts a local Ray for the sweep.
    cpus_per_task: the CPU request of one run (1: one run per core, like the local pool).
    num_cpus: CPUs of a local Ray (default: this machine's).
    poll_s: how often the driver drains progress while it waits for results.
    """

    def __init__(
        self,
        address: str | None = None,
        cpus_per_task: float = 1.0,
        num_cpus: int | None = None,
        poll_s: float = 0.5,
    ) -> None:
        self.address = address or None
        self.cpus_per_task = cpus_per_task
        self.num_cpus = num_cpus
        self.poll_s = poll_s

    def run(self, fn, items, on_result, on_progress) -> None:  # typed as Runner.run
        """Submit every item, then report results and progress as they arrive."""
        if not items:
            return
        ray = _ray()
        init_ray(self.address, self.num_cpus)
        log = ray.remote(num_cpus=0)(_ProgressLog).remote()
        try:
            sink = _ActorSink(log)
            task = ray.remote(num_cpus=self.cpus_per_task, max_retries=0)(_call)
            fn_ref = ray.put(fn)
            pending = {task.remote(fn_ref, item, sink): item for item in items}
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1, timeout=self.poll_s)
                self._drain(ray, log, on_progress)
                for ref in done:
                    on_result(pending.pop(ref), ray.get(ref))
            self._drain(ray, log, on_progress)
        finally:
            ray.kill(log)

    @staticmethod
    def _drain(ray: Any, log: Any, on_progress: ProgressSink) -> None:
        for key, steps in ray.get(log.drain.remote()):
            on_progress(key, steps)

"""The trial workers' fork server: which context, at which niceness, and starting it early.

Every trial worker is a fork of one fork server that has imported and warmed up the
learner stack once (``app.workers.preload``: some 8 s on the 2-core machine). ``dualguide
serve`` starts it before it imports the web application (:func:`start_early`), so the
two start-ups overlap instead of following each other; the supervisor's ``warm_up`` then
finds it running and only waits for its preload to finish. This module imports nothing
heavy for that reason.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
from multiprocessing import forkserver
from multiprocessing.context import ForkServerContext
from typing import Any


def context(preload: bool = True) -> ForkServerContext:
    """A fork server that preloads the learner stack (``app.workers.preload``).

    preload=False (a test's learner factory, which needs no torch or robosuite): the fork
    server starts bare, so a server restarted many times in a row stays light.
    """
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["app.workers.preload"] if preload else [])
    return ctx


def worker_priority(settings: Any) -> int:
    """The workers' niceness: ``worker_nice`` above this process's."""
    return min(19, os.getpriority(os.PRIO_PROCESS, 0) + settings.worker_nice)


def ensure_running(priority: int) -> None:
    """Start the fork server, if it is not running, from a thread niced to ``priority``.

    On Linux a niceness belongs to a thread and a child takes its creator's, so the fork
    server (and every worker forked from it) starts at ``priority`` while this process
    keeps its own. Returns once the process is started; its preload goes on meanwhile.
    """
    failed: list[BaseException] = []

    def start() -> None:
        try:
            os.setpriority(os.PRIO_PROCESS, 0, priority)  # this thread only
        except OSError:
            pass
        try:
            forkserver.ensure_running()
        except BaseException as exc:  # re-raised in the caller's thread
            failed.append(exc)

    thread = threading.Thread(target=start, name="fork-server-start")
    thread.start()
    thread.join()
    if failed:
        raise failed[0]


def start_early(settings: Any) -> bool:
    """Start the fork server now, for the supervisor this process will run (True if so).

    Only for local workers (the Ray executor runs trials elsewhere); a failure here is
    left to the supervisor's own start, which reports it.
    """
    if getattr(settings, "executor", "local") != "local":
        return False
    try:
        context(preload=not settings.learner_factory)
        ensure_running(worker_priority(settings))
    except Exception:  # noqa: BLE001 (the supervisor starts it and reports the problem)
        return False
    return True

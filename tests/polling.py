"""Waits in tests: for a participant's next pending query over HTTP, or for any condition.

from tests.polling import pending_query, wait_until
query = pending_query(http, token)  # the first pending query
query = pending_query(http, token, after=query["id"])  # the next, a new one
pid = wait_until(lambda: supervisor.pid)  # the first truthy value of a check
wait_until(lambda: not pid_alive(pid))  # a process gone (a zombie counts as gone)
supervisor_ticks(web.state.supervisor)  # 3 more supervisor rounds: it had its chances
"""

from __future__ import annotations

import os
import time

import httpx


def pending_query(
    http: httpx.Client, token: str, after: int | None = None, timeout: float = 60
) -> dict:
    """The participant's pending query once there is one whose id is not ``after``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        query = http.get(f"/p/{token}/api/state").json()["query"]
        if query and query["id"] != after:
            return query
        time.sleep(0.1)
    raise AssertionError("no new query")


def wait_until(check, timeout: float = 60.0):  # noqa: ANN001, ANN201 (any truthy value)
    """``check()``'s first truthy value, polled every 50 ms for up to ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError("timed out")


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, exited but not yet reaped, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as fh:
        return fh.read().rsplit(")", 1)[1].split()[0] != "Z"


def supervisor_ticks(supervisor, n: int = 3, timeout: float = 30.0) -> None:  # noqa: ANN001
    """Return once ``n`` more ticks of the in-process ``supervisor`` have ended.

    For a check that something did *not* happen: the supervisor has had at least ``n - 1``
    whole rounds to do it. Counts the calls of its ``tick`` (wrapped on the instance, once).
    """
    import threading

    counter = getattr(supervisor, "_test_ticks", None)
    if counter is None:
        counter = supervisor._test_ticks = {"n": 0, "cond": threading.Condition()}
        inner = supervisor.tick

        def counted() -> None:
            inner()
            with counter["cond"]:
                counter["n"] += 1
                counter["cond"].notify_all()

        supervisor.tick = counted
    with counter["cond"]:
        target = counter["n"] + n
        if not counter["cond"].wait_for(lambda: counter["n"] >= target, timeout):
            raise AssertionError(f"the supervisor ran {counter['n']} ticks, not {target}")

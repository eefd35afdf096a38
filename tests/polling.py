"""Wait, over HTTP, for the participant's next pending query (tests on a live server).

from tests.polling import pending_query
query = pending_query(http, token)                 # the first pending query
query = pending_query(http, token, after=query["id"])  # the next, a new one
"""

from __future__ import annotations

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

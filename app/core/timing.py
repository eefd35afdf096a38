"""Request timing for diagnosing latency: each request's time in the app, and event-loop lag.

Off unless the setting ``timing_log`` (``DUALGUIDE_TIMING_LOG``) names a file. Then every HTTP request appends one
line ``req <wall start> <ms in the app> <method> <path> <status>`` and a watcher task
appends ``lag <wall time> <ms>`` whenever the event loop woke up more than 5 ms late from
a 10 ms sleep (something held the loop, or the process waited for a core). Comparing a
client's latency with the app's own time tells queueing (in the loop, the kernel or the
socket) from work (in a route). Used by ``bench/api_load.py --diagnose``.
"""

from __future__ import annotations

import asyncio
import time
from typing import IO, Any

LAG_SLEEP_S = 0.010
LAG_REPORT_MS = 5.0


class TimingMiddleware:
    """Pure ASGI middleware that logs each request's start and duration in the app."""

    def __init__(self, app: Any, path: str) -> None:
        self.app = app
        self.out: IO[str] = open(path, "a", buffering=1)  # noqa: SIM115 (process lifetime)
        self._watcher: asyncio.Task | None = None

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        if self._watcher is None:
            self._watcher = asyncio.get_running_loop().create_task(self._watch_lag())
        wall, began = time.time(), time.perf_counter()
        status = [0]

        async def send_status(message: dict) -> None:
            if message["type"] == "http.response.start":
                status[0] = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_status)
        finally:
            took = (time.perf_counter() - began) * 1000
            self.out.write(
                f"req {wall:.4f} {took:.2f} {scope['method']} {scope['path']} {status[0]}\n"
            )

    async def _watch_lag(self) -> None:
        while True:
            began = time.perf_counter()
            await asyncio.sleep(LAG_SLEEP_S)
            late = (time.perf_counter() - began - LAG_SLEEP_S) * 1000
            if late > LAG_REPORT_MS:
                self.out.write(f"lag {time.time():.4f} {late:.1f}\n")

"""Caps that keep one client from taking the server's memory: body sizes and logins.

- ``BodyLimitMiddleware``: every request body has a byte cap (a participant's JSON a few
  KB, an experimenter's form or JSON larger, for the study texts). A declared
  ``Content-Length`` over the cap is answered 413 before a byte of the body is read; a
  body without one (chunked) is counted as it arrives and refused with 413 as soon as it
  passes the cap, so no more than the cap is ever held.
- ``HeadLimitMiddleware``: a request's head (request line and headers) has caps, its
  total bytes (``head_max_bytes``, 16 KiB) and its number of headers (``head_max_count``,
  100); over either, 431. This is the exact check of a head the server parsed; that a
  head over the byte cap is never read whole (a 64 MB header) is the server protocol's
  job (``app/core/http_protocols.py``, which ``dualguide serve`` uses and uvicorn's
  command line names with ``--http``). A NUL in the address (path or query string) is
  refused there too (400): no route takes one, and PostgreSQL cannot compare text with it.
- ``LoginLimiter``: login attempts per client address and per (username, client address)
  within a sliding window; over either, 429 with ``Retry-After`` (seconds until the oldest
  attempt of the window expires). A username's count is kept per address, so guesses from
  one address never lock its owner out from another; a lock only refuses logins, never a
  session already open. An attempt counts from its start (so parallel guesses count too); a
  successful one is taken back, so the limits are on wrong logins.
- ``HashSlots``: at most ``login_hash_concurrency`` argon2 checks at once (each takes about
  64 MiB); further logins wait for a slot rather than allocate in parallel.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any, TypeVar

from anyio import CapacityLimiter, to_thread
from starlette.exceptions import HTTPException

from app.core.config import Settings

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]
T = TypeVar("T")

#: The login form is three short fields: its body never needs more than this.
LOGIN_BODY_MAX = 4096


def body_cap(path: str, settings: Settings) -> int:
    """The byte cap of a request body to ``path``."""
    if path.startswith("/p/"):
        return settings.participant_body_max
    if path == "/admin/login":
        return LOGIN_BODY_MAX
    return settings.admin_body_max


def _too_large(cap: int) -> HTTPException:
    return HTTPException(
        status_code=413, detail=f"request body too large: at most {cap} bytes are accepted here"
    )


class HTTPMiddleware:
    """Base of an ASGI middleware that acts on HTTP requests (other scopes pass through).

    A subclass writes ``http``; ``self.app`` is the wrapped app, ``self.settings`` the
    server's settings.
    """

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app, self.settings = app, settings

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        await self.http(scope, receive, send)

    async def http(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Handle one HTTP request (``scope["type"] == "http"``)."""
        raise NotImplementedError


class BodyLimitMiddleware(HTTPMiddleware):
    """ASGI middleware: 413 for a body over its path's cap, before it is read whole."""

    async def http(self, scope: Scope, receive: Receive, send: Send) -> None:
        cap = body_cap(scope["path"], self.settings)
        declared = _content_length(scope)
        if declared is not None and declared > cap:
            await _send_413(send, cap)
            return
        seen = 0

        async def counted() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > cap:  # the route's body parser sees an HTTP error, not the bytes
                    raise _too_large(cap)
            return message

        await self.app(scope, counted, send)


def _content_length(scope: Scope) -> int | None:
    for name, value in scope.get("headers", ()):
        if name == b"content-length":
            try:
                return int(value)
            except ValueError:
                return None
    return None


async def _send_413(send: Send, cap: int) -> None:
    body = (
        b'{"detail":"request body too large: at most ' + str(cap).encode() + b" bytes are "
        b'accepted here"}'
    )
    await _send_json(send, 413, body)


def head_too_large_body(max_bytes: int, max_count: int) -> bytes:
    """The body (JSON) of a 431: what the caps are."""
    return (
        b'{"detail":"request head too large: at most '
        + str(max_bytes).encode()
        + b" bytes of request line and headers and "
        + str(max_count).encode()
        + b' headers are accepted"}'
    )


def head_size(scope: Scope) -> int:
    """The bytes of a request's head as sent (request line, headers, their CRLFs)."""
    line = len(scope.get("method", "")) + len(scope.get("raw_path") or b"") + 12
    if scope.get("query_string"):
        line += 1 + len(scope["query_string"])
    return line + sum(len(name) + len(value) + 4 for name, value in scope["headers"]) + 2


class HeadLimitMiddleware(HTTPMiddleware):
    """ASGI middleware: 431 for a request with too many headers or too large a head, 400
    for a NUL in its address."""

    async def http(self, scope: Scope, receive: Receive, send: Send) -> None:
        max_bytes, max_count = self.settings.head_max_bytes, self.settings.head_max_count
        if len(scope["headers"]) > max_count or head_size(scope) > max_bytes:
            await _send_json(send, 431, head_too_large_body(max_bytes, max_count))
        elif "\x00" in scope["path"] or b"%00" in scope.get("query_string", b""):
            body = b'{"detail":"invalid address: it holds a NUL character (%00)"}'
            await _send_json(send, 400, body)
        else:
            await self.app(scope, receive, send)


async def _send_json(send: Send, status: int, body: bytes) -> None:
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


class LoginLimiter:
    """Sliding-window counts of login attempts per client address and per (username,
    address)."""

    def __init__(self, per_address: int, per_username: int, window_s: float) -> None:
        self.limits = {"address": per_address, "username": per_username}
        self.window_s = window_s
        self._seen: dict[tuple[str, ...], deque[float]] = {}
        self._lock = threading.Lock()

    @classmethod
    def from_settings(cls, settings: Settings) -> LoginLimiter:
        """The limiter configured by ``login_max_per_*`` and ``login_window_s``."""
        return cls(
            settings.login_max_per_address, settings.login_max_per_username, settings.login_window_s
        )

    def attempt(self, address: str, username: str, now: float | None = None) -> float:
        """Count one attempt; 0 if allowed, else the seconds until one would be (Retry-After).

        A refused attempt is not counted, so a client that keeps trying is let in again as
        soon as its window allows, not later.
        """
        now = time.monotonic() if now is None else now
        keys = self._keys(address, username)
        with self._lock:
            wait = 0.0
            for key in keys:
                times = self._window(key, now)
                if len(times) >= self.limits[key[0]]:
                    wait = max(wait, times[0] + self.window_s - now)
            if wait > 0:
                return wait
            for key in keys:
                self._seen.setdefault(key, deque()).append(now)
            if len(self._seen) > 100_000:  # many addresses: drop the windows that are empty
                self._prune(now)
            return 0.0

    def succeeded(self, address: str, username: str) -> None:
        """A login succeeded: its attempt is not held against the address or the name
        (the limits count wrong logins; counting at the start keeps parallel guesses in)."""
        with self._lock:
            for key in self._keys(address, username):
                times = self._seen.get(key)
                if times:
                    times.pop()

    @staticmethod
    def _keys(address: str, username: str) -> list[tuple[str, ...]]:
        return [("address", address), ("username", username.strip().lower()[:200], address)]

    def _window(self, key: tuple[str, ...], now: float) -> deque[float]:
        times = self._seen.get(key, deque())
        while times and times[0] <= now - self.window_s:
            times.popleft()
        return times

    def _prune(self, now: float) -> None:
        for key in [k for k, t in self._seen.items() if not t or t[-1] <= now - self.window_s]:
            del self._seen[key]


def retry_after(seconds: float) -> str:
    """``Retry-After`` header value: whole seconds, at least 1."""
    return str(max(1, math.ceil(seconds)))


class HashSlots:
    """At most ``n`` password hash checks at once: ``await slots.run(check, ...)``.

    Further checks wait on the event loop, not in a thread, so a burst of logins holds
    neither memory nor the thread pool the other routes need.
    """

    def __init__(self, n: int) -> None:
        self.n = n
        self._limiter: CapacityLimiter | None = None

    async def run(self, fn: Callable[..., T], *args: Any) -> T:
        """``fn(*args)`` in a worker thread once a slot is free."""
        if self._limiter is None:  # made in the running loop (anyio needs one)
            self._limiter = CapacityLimiter(self.n)
        return await to_thread.run_sync(fn, *args, limiter=self._limiter)

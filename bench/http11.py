"""A minimal keep-alive HTTP/1.1 client on asyncio streams, for load benchmarks on loopback.

The load bench runs 50 participants in one Python process on the same 2 cores as the
server it measures. httpx's ``AsyncClient`` cost that process ~6 ms of CPU per request
(connection-pool bookkeeping, anyio wrappers, an import look-up per call; profiled with
py-spy), so the client's own event loop fell behind and its lags (up to 150 ms) were
counted in the server's latency. This client does only what a page's fetch needs: one
connection per participant (as a browser tab reuses its connection), a request line and
headers out, a status line, headers and a ``Content-Length`` or chunked body in.

    conn = Connection("127.0.0.1", 8000)
    reply = await conn.request("GET", "/p/abc/api/state", headers={"If-None-Match": tag})
    reply.status_code, reply.headers["etag"], reply.json()
"""

from __future__ import annotations

import asyncio
import json
import time
from dataclasses import dataclass
from typing import Any


class HTTPFailure(Exception):
    """A request got no complete answer: connection refused or reset, timeout, bad reply."""


@dataclass
class Reply:
    """A response: status, headers (names lower-cased) and the body."""

    status_code: int
    headers: dict[str, str]
    content: bytes

    def json(self) -> Any:
        """The body parsed as JSON."""
        return json.loads(self.content)

    @property
    def text(self) -> str:
        """The body as text."""
        return self.content.decode("utf-8", "replace")


class Connection:
    """One keep-alive connection to ``host:port``; reconnects after a failure or a close."""

    def __init__(self, host: str, port: int, timeout_s: float = 10.0) -> None:
        self.host, self.port, self.timeout_s = host, port, timeout_s
        self._reader: asyncio.StreamReader | None = None
        self._writer: asyncio.StreamWriter | None = None

    async def request(
        self,
        method: str,
        path: str,
        json_body: Any = None,
        headers: dict[str, str] | None = None,
    ) -> Reply:
        """Send one request and read its whole answer (HTTPFailure when there is none).

        A kept-alive connection the server closed while it was idle (uvicorn closes them
        after 5 s) fails at once with nothing read; the request is sent again on a new
        connection, as a browser does.
        """
        for attempt in (0, 1):
            reused = self._writer is not None
            try:
                async with asyncio.timeout(self.timeout_s):
                    return await self._exchange(method, path, json_body, headers or {})
            except asyncio.IncompleteReadError as exc:
                self.close()
                if reused and attempt == 0 and not exc.partial:
                    continue
                raise HTTPFailure(f"{method} {path}: {exc!r}") from exc
            except (OSError, EOFError, TimeoutError, ValueError) as exc:
                self.close()
                if reused and attempt == 0 and isinstance(exc, ConnectionResetError):
                    continue
                raise HTTPFailure(f"{method} {path}: {exc!r}") from exc
        raise AssertionError("unreachable")

    async def _exchange(
        self, method: str, path: str, json_body: Any, headers: dict[str, str]
    ) -> Reply:
        if self._writer is None:
            self._reader, self._writer = await asyncio.open_connection(self.host, self.port)
        body = b"" if json_body is None else json.dumps(json_body).encode()
        lines = [f"{method} {path} HTTP/1.1", f"Host: {self.host}:{self.port}"]
        if json_body is not None or method in ("POST", "PUT", "PATCH"):
            lines += ["Content-Type: application/json", f"Content-Length: {len(body)}"]
        lines += [f"{k}: {v}" for k, v in headers.items()]
        self._writer.write(("\r\n".join(lines) + "\r\n\r\n").encode() + body)
        reader = self._reader
        assert reader is not None
        head = await reader.readuntil(b"\r\n\r\n")
        status_line, *header_lines = head.decode("latin-1").split("\r\n")
        status = int(status_line.split(" ", 2)[1])
        got: dict[str, str] = {}
        for line in header_lines:
            if line:
                name, _, value = line.partition(":")
                got[name.strip().lower()] = value.strip()
        if status in (204, 304) or 100 <= status < 200 or method == "HEAD":
            content = b""
        elif "content-length" in got:
            content = await reader.readexactly(int(got["content-length"]))
        elif got.get("transfer-encoding", "").lower() == "chunked":
            content = await _read_chunked(reader)
        else:  # the body runs to the connection's close
            content = await reader.read()
            got["connection"] = "close"
        if got.get("connection", "").lower() == "close":
            self.close()
        return Reply(status, got, content)

    def close(self) -> None:
        """Drop the connection (the next request opens a new one)."""
        if self._writer is not None:
            self._writer.close()
        self._reader = self._writer = None


async def _read_chunked(reader: asyncio.StreamReader) -> bytes:
    parts = []
    while True:
        size = int((await reader.readuntil(b"\r\n")).split(b";")[0], 16)
        if size == 0:
            await reader.readuntil(b"\r\n")  # (no trailers from our server)
            return b"".join(parts)
        parts.append(await reader.readexactly(size))
        await reader.readexactly(2)


async def event_stream(host: str, port: int, path: str, states: asyncio.Queue) -> None:
    """Read the server-sent events at ``path`` into ``states`` (each ``state`` event's JSON,
    with the time it arrived) until the server closes the stream or the task is cancelled.

    A connection of its own (as a browser's ``EventSource``); the body is chunked.
    """
    reader, writer = await asyncio.open_connection(host, port)
    try:
        request = f"GET {path} HTTP/1.1\r\nHost: {host}:{port}\r\nAccept: text/event-stream\r\n\r\n"
        writer.write(request.encode())
        head = await reader.readuntil(b"\r\n\r\n")
        status = int(head.split(b" ", 2)[1])
        if status != 200:
            raise HTTPFailure(f"GET {path}: {status}")
        buffer = b""
        while True:
            size = int((await reader.readuntil(b"\r\n")).split(b";")[0], 16)
            if size == 0:
                return
            buffer += await reader.readexactly(size)
            await reader.readexactly(2)
            buffer = buffer.replace(b"\r\n", b"\n")
            while b"\n\n" in buffer:
                event, buffer = buffer.split(b"\n\n", 1)
                fields = dict(
                    line.split(": ", 1) for line in event.decode().split("\n") if ": " in line
                )
                if fields.get("event") == "state" and "data" in fields:
                    states.put_nowait((time.monotonic(), json.loads(fields["data"])))
    finally:
        writer.close()

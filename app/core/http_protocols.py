"""uvicorn HTTP protocols that stop reading a request head at its cap: 431, never the whole head.

An ASGI middleware sees a request only once the server has parsed its head, so it cannot
keep a 64 MB header out of memory; these protocols count the head's bytes as they arrive
and answer 431 (``Request Header Fields Too Large``) once they pass
``Settings.head_max_bytes``. The exact caps (total bytes and number of headers of a head
that was parsed) are ``HeadLimitMiddleware``'s (``app/core/limits.py``); a protocol only
bounds what a head may cost before that (its cap plus one socket read, at most 256 KiB).

- ``HttpToolsHeadCap``: uvicorn's httptools protocol (llhttp has no header size limit of
  its own: a 64 MB header is read whole, 14 s and +60 MB measured). The bytes fed while a
  head is open are counted after each read; a head that began within a read is counted
  from the next one, so a pipelined request's head after another's body is never blamed
  for that body; its 431 follows the answers to the requests before it.
- ``H11HeadCap``: uvicorn's h11 protocol with h11's incomplete-event limit set to the cap;
  h11 flags a head still incomplete past it (``error_status_hint`` 431), which uvicorn
  answers 400; here it is 431.
- ``HeadCapProtocol``: the first of the two whose parser is installed (as uvicorn's
  ``auto``).

After a 431 the connection is closed gracefully: the response is written, the write side
shut, and what the client still sends is read and dropped for at most ``LINGER_S`` (a close
with unread data would reset the connection, and the client could lose the response).

``dualguide serve`` uses ``HeadCapProtocol``; with uvicorn's own command line, name it:
``uvicorn app.main:create_app --factory --http app.core.http_protocols:HeadCapProtocol``.
The caps come from the served application's settings (``web.state.settings``), else the
defaults.
"""

from __future__ import annotations

import asyncio
from typing import Any

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

from app.core.config import Settings
from app.core.limits import head_too_large_body

#: Seconds a refused connection keeps draining the client's bytes before it is closed.
LINGER_S = 1.0


def head_caps(config: Any) -> tuple[int, int]:
    """(bytes, headers) caps of a request head: the settings of ``config``'s application.

    The application may be wrapped (uvicorn's middlewares keep it as ``.app``).
    """
    app = getattr(config, "loaded_app", None)
    for _ in range(8):
        settings = getattr(getattr(app, "state", None), "settings", None)
        if isinstance(settings, Settings):
            return settings.head_max_bytes, settings.head_max_count
        app = getattr(app, "app", None)
        if app is None:
            break
    fields = Settings.model_fields
    return fields["head_max_bytes"].default, fields["head_max_count"].default


def response_431(max_bytes: int, max_count: int) -> bytes:
    """A complete 431 response that closes the connection."""
    body = head_too_large_body(max_bytes, max_count)
    return (
        b"HTTP/1.1 431 Request Header Fields Too Large\r\n"
        b"content-type: application/json\r\n"
        b"content-length: " + str(len(body)).encode() + b"\r\n"
        b"connection: close\r\n\r\n" + body
    )


class _Refusal:
    """The 431 and the lingering close shared by both protocols (a mixin)."""

    transport: asyncio.Transport
    loop: asyncio.AbstractEventLoop
    head_max_bytes: int
    head_max_count: int
    refused: bool = False

    def _refuse_head(self) -> None:
        self.refused = True
        self._unset_keepalive_if_required()  # type: ignore[attr-defined]
        self.transport.write(response_431(self.head_max_bytes, self.head_max_count))
        if self.transport.can_write_eof():
            self.transport.write_eof()
        self.transport.resume_reading()  # drain (uvicorn may have paused reading)
        self.loop.call_later(LINGER_S, self.transport.close)


class H11HeadCap(_Refusal, H11Protocol):
    """uvicorn's h11 protocol: a head still incomplete past ``head_max_bytes`` gets 431."""

    def __init__(self, config: Any, server_state: Any, app_state: dict, _loop: Any = None) -> None:
        super().__init__(config, server_state, app_state, _loop)
        self.head_max_bytes, self.head_max_count = head_caps(self.config)
        self.conn = _H11Connection(h11.SERVER, max_incomplete_event_size=self.head_max_bytes)

    def data_received(self, data: bytes) -> None:
        if not self.refused:
            super().data_received(data)

    def send_400_response(self, msg: str) -> None:
        if self.conn.head_too_large:
            self._refuse_head()
        else:
            super().send_400_response(msg)


class _H11Connection(h11.Connection):
    """An h11 connection that remembers whether its error was an over-long head."""

    head_too_large = False

    def next_event(self) -> Any:
        try:
            return super().next_event()
        except h11.RemoteProtocolError as exc:
            if exc.error_status_hint == 431:
                self.head_too_large = True
            raise


try:
    from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol
except ImportError:  # pragma: no cover (httptools comes with uvicorn[standard])
    HeadCapProtocol: type[asyncio.Protocol] = H11HeadCap
else:

    class HttpToolsHeadCap(_Refusal, HttpToolsProtocol):
        """uvicorn's httptools protocol: a head past ``head_max_bytes`` gets 431 unread."""

        def __init__(
            self, config: Any, server_state: Any, app_state: dict, _loop: Any = None
        ) -> None:
            super().__init__(config, server_state, app_state, _loop)
            self.head_max_bytes, self.head_max_count = head_caps(self.config)
            self._in_head = False
            self._head_began = False  # during the current read
            self._head_bytes = 0  # of the open head, in the reads before the current one
            self._refusal_due = False  # a 431 waits for the responses to earlier requests

        def data_received(self, data: bytes) -> None:
            if self.refused:
                return
            self._head_began = False
            super().data_received(data)
            if not self._in_head or self.parser is None or self.transport.is_closing():
                return
            self._head_bytes = 0 if self._head_began else self._head_bytes + len(data)
            if self._head_bytes > self.head_max_bytes:
                self._refuse_head()

        def on_message_begin(self) -> None:
            super().on_message_begin()
            self._in_head = self._head_began = True
            self._head_bytes = 0

        def on_headers_complete(self) -> None:
            self._in_head = False
            super().on_headers_complete()

        def _refuse_head(self) -> None:
            if self.pipeline or (self.cycle is not None and not self.cycle.response_complete):
                self.refused = True  # what follows is dropped; the answers before go first
                self._refusal_due = True
                return
            super()._refuse_head()

        def on_response_complete(self) -> None:
            super().on_response_complete()
            idle = not self.pipeline and (self.cycle is None or self.cycle.response_complete)
            if self._refusal_due and idle and not self.transport.is_closing():
                self._refusal_due = False
                super()._refuse_head()

    HeadCapProtocol = HttpToolsHeadCap

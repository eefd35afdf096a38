"""Clear errors when the data folder cannot be written (full disk, read-only): 503, not a hang.

A study server whose disk fills up or whose data folder turns read-only cannot save
answers or clips. Instead of a bare 500 (or a page that waits forever for a clip that is
never written), every page and API call then answers 503 with a message saying what is
wrong and what to do, for the experimenter's pages and the participant's alike:

- ``probe_storage(data_dir)`` writes, syncs and removes a small file in the data folder
  and its ``clips`` folder; it returns the problem as a sentence, or None.
- ``StorageGuard`` (ASGI middleware) re-probes every ``interval_s`` seconds in a thread of
  its own and, while there is a problem, answers every request except ``/static`` with it. When the
  disk has room again the next probe clears it and the study goes on by itself.
- ``install_storage_guard(app, data_dir)`` adds the middleware and maps storage errors
  raised inside a request (SQLite "database or disk is full" / "readonly database", an
  ``OSError`` ENOSPC / EROFS / EACCES) to the same 503 instead of a 500.
- ``storage_error_app(problem)`` is what ``create_app`` serves when the data folder is
  unusable at start (the schema cannot even be checked): the same 503 everywhere.
"""

from __future__ import annotations

import errno
import os
import threading
import time
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import HTMLResponse, JSONResponse, Response

MIN_FREE_BYTES = 1 << 20
"""Below this much free space the data folder counts as full (SQLite and clips need room)."""

PROBE_BYTES = 64 * 1024

_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)
_READ_ONLY = (errno.EROFS, errno.EACCES, errno.EPERM)


def describe(data_dir: Path, exc: BaseException | None = None, kind: str = "") -> str:
    """The sentence shown to people for a storage problem of ``data_dir``."""
    if not kind and isinstance(exc, OSError):
        kind = "full" if exc.errno in _FULL else "read-only"
    reason = f" ({exc.strerror or exc})" if isinstance(exc, OSError) else ""
    if kind == "full":
        return (
            f"The study server's data folder {data_dir} is full{reason}: answers and clips "
            "cannot be saved. Free some disk space there; the study goes on by itself once "
            "there is room again."
        )
    return (
        f"The study server's data folder {data_dir} is read-only or not writable{reason}: "
        "answers and clips cannot be saved. Make it writable (check the mount and the "
        "permissions), then restart the server if this page does not clear by itself."
    )


def probe_storage(data_dir: Path) -> str | None:
    """Write, sync and remove a small file in the data and clips folders; the problem or None."""
    data_dir = Path(data_dir)
    for folder in (data_dir, data_dir / "clips"):
        probe = folder / f".write-probe-{os.getpid()}-{threading.get_ident()}"
        try:
            folder.mkdir(parents=True, exist_ok=True)
            fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            try:
                os.write(fd, b"\0" * PROBE_BYTES)
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError as exc:
            return describe(data_dir, exc)
        finally:
            try:
                probe.unlink()
            except OSError:
                pass
    try:
        stats = os.statvfs(data_dir)
    except OSError as exc:
        return describe(data_dir, exc)
    if stats.f_bavail * stats.f_frsize < MIN_FREE_BYTES:
        return describe(data_dir, kind="full")
    return None


def storage_problem_of(exc: BaseException) -> bool:
    """Whether ``exc`` (raised while handling a request) means the data folder is unusable."""
    if isinstance(exc, OSError):
        return exc.errno in _FULL + _READ_ONLY
    text = str(getattr(exc, "orig", exc)).lower()
    return any(
        s in text
        for s in (
            "database or disk is full",
            "readonly database",
            "read-only",
            "unable to open database",
            "disk i/o error",
        )
    )


def _wants_html(scope: dict[str, Any]) -> bool:
    path = scope.get("path", "")
    if "/api/" in path or path.endswith((".csv", ".json", ".mp4")):
        return False
    accept = next((v for k, v in scope.get("headers", []) if k == b"accept"), b"")
    return scope.get("method") == "GET" and b"text/html" in accept


def error_response(problem: str, html: bool) -> Response:
    """The 503 answer for ``problem`` (a page for browsers, JSON for API calls)."""
    headers = {"Retry-After": "10", "Cache-Control": "no-store"}
    if html:
        from app.deps import templates

        page = templates.env.get_template("error.html")
        body = page.render(message=problem, status=503, request=None)
        return HTMLResponse(body, status_code=503, headers=headers)
    return JSONResponse({"detail": problem}, status_code=503, headers=headers)


class StorageGuard:
    """ASGI middleware: while the data folder is unusable, every request gets the 503."""

    def __init__(self, app: Any, data_dir: Path, interval_s: float = 2.0) -> None:
        self.app = app
        self.data_dir = Path(data_dir)
        self.interval_s = interval_s
        self._checked = 0.0
        self._problem: str | None = None
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def problem(self) -> str | None:
        """The current problem, as last probed by the guard's thread (every ``interval_s``).

        The probe (a small write and fsync) runs in a background thread, never in the
        request path, so requests do not pay for it; the first call probes at once.
        """
        if self._thread is None:
            with self._lock:
                if self._thread is None:
                    self._problem = probe_storage(self.data_dir)
                    self._checked = time.monotonic()
                    self._thread = threading.Thread(
                        target=self._watch, name="storage-guard", daemon=True
                    )
                    self._thread.start()
        return self._problem

    def _watch(self) -> None:
        while True:
            time.sleep(max(0.0, self._checked + self.interval_s - time.monotonic()))
            self._problem = probe_storage(self.data_dir)
            self._checked = time.monotonic()

    def report(self, problem: str) -> None:
        """A request hit a storage error: remember it until the next probe."""
        self._problem = problem
        self._checked = time.monotonic()

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http" or scope.get("path", "").startswith("/static"):
            await self.app(scope, receive, send)
            return
        problem = self.problem()
        if problem is None:
            await self.app(scope, receive, send)
            return
        await error_response(problem, _wants_html(scope))(scope, receive, send)


def install_storage_guard(web: FastAPI, data_dir: Path) -> None:
    """Add the guard and map storage errors inside requests to its 503."""
    web.add_middleware(StorageGuard, data_dir=data_dir)

    def _guard() -> StorageGuard | None:
        stack = getattr(web, "middleware_stack", None)
        while stack is not None:
            if isinstance(stack, StorageGuard):
                return stack
            stack = getattr(stack, "app", None)
        return None

    async def _storage_error(request: Request, exc: Exception) -> Response:
        if not storage_problem_of(exc):
            import logging

            logging.getLogger("dualguide").error(
                "unexpected error on %s", request.url.path, exc_info=exc
            )
            return JSONResponse(
                {"detail": "internal error; the experimenter can see the log"}, status_code=500
            )
        problem = probe_storage(data_dir) or describe(
            data_dir,
            exc if isinstance(exc, OSError) else None,
            kind="" if isinstance(exc, OSError) else _kind_of(exc),
        )
        guard = _guard()
        if guard is not None:
            guard.report(problem)
        return error_response(problem, _wants_html(request.scope))

    from sqlalchemy.exc import OperationalError

    web.add_exception_handler(OperationalError, _storage_error)
    web.add_exception_handler(OSError, _storage_error)


def _kind_of(exc: BaseException) -> str:
    text = str(getattr(exc, "orig", exc)).lower()
    return "full" if "full" in text else "read-only"


def storage_error_app(problem: str) -> FastAPI:
    """An app that answers every request with the storage problem (an unusable folder at start)."""
    from fastapi.staticfiles import StaticFiles

    import dualguide_data

    web = FastAPI(title="dualguide study server (data folder unusable)")
    web.state.storage_problem = problem
    web.mount("/static", StaticFiles(directory=dualguide_data.resource("static")), name="static")

    @web.api_route("/{path:path}", methods=["GET", "POST", "PUT", "DELETE", "PATCH"])
    async def _everything(request: Request, path: str) -> Response:
        return error_response(problem, _wants_html(request.scope))

    return web

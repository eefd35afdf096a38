"""The study server's FastAPI application: ``create_app(settings)``.

On start it brings the schema to head (Alembic), opens the database and starts the
supervisor of trial workers; every module in ``app/routes`` that exports ``router`` is
included (so another part can add a page by adding a module).
"""

from __future__ import annotations

import importlib
import logging
import pkgutil
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException
from uvicorn.middleware.proxy_headers import ProxyHeadersMiddleware

import app.routes
import dualguide_data
from app.core.config import Settings, load_settings, private_file
from app.core.errors import StudyError
from app.core.headers import SecurityHeadersMiddleware
from app.core.limits import BodyLimitMiddleware, HashSlots, HeadLimitMiddleware, LoginLimiter
from app.core.server_log import log_to_stderr
from app.core.timing import TimingMiddleware
from app.db import make_engine, make_sessionmaker, upgrade_to_head
from app.deps import NotLoggedIn, templates
from app.services.storage_guard import install_storage_guard, probe_storage, storage_error_app
from app.workers.supervisor import Supervisor

log = logging.getLogger("dualguide")


def create_app(settings: Settings | None = None, start_workers: bool = True) -> FastAPI:
    """The application for ``settings`` (default: from the environment)."""
    log_to_stderr()
    settings = (settings or load_settings()).resolved()
    problem = probe_storage(settings.data_dir)
    if problem is not None:  # full or read-only: every page says so (503), nothing hangs
        log.error("%s", problem)
        return storage_error_app(problem)
    settings.clips_dir.mkdir(parents=True, exist_ok=True)
    private_database(settings.database_url)
    upgrade_to_head(settings.database_url)
    engine = make_engine(settings.database_url)
    sessions = make_sessionmaker(engine)
    supervisor = Supervisor(settings, sessions)

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        if start_workers:
            supervisor.start()
        try:
            yield
        finally:
            feed = getattr(web.state, "change_feed", None)  # (app.routes.events)
            if feed is not None:
                await feed.stop()
            supervisor.stop()
            engine.dispose()

    # /docs and /openapi.json are routes of app/routes/docs.py (experimenters only)
    web = FastAPI(
        title="dualguide study server",
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
        openapi_url=None,
    )
    web.state.settings = settings
    web.state.engine = engine
    web.state.sessions = sessions
    web.state.supervisor = supervisor
    web.state.login_limiter = LoginLimiter.from_settings(settings)
    web.state.hash_slots = HashSlots(settings.login_hash_concurrency)
    if settings.proxies:  # X-Forwarded-For/-Proto believed from these peers only
        web.add_middleware(ProxyHeadersMiddleware, trusted_hosts=settings.proxies)
    web.add_middleware(BodyLimitMiddleware, settings=settings)
    web.add_middleware(HeadLimitMiddleware, settings=settings)
    web.add_middleware(SecurityHeadersMiddleware, settings=settings)
    web.mount("/static", StaticFiles(directory=dualguide_data.resource("static")), name="static")
    _add_error_handlers(web)
    install_storage_guard(web, settings.data_dir)
    for router in discover_routers():
        web.include_router(router)
    if settings.timing_log:  # diagnosis only: outermost, so it sees all the app's time
        web.add_middleware(TimingMiddleware, path=settings.timing_log)
    return web


def private_database(url: str) -> None:
    """A SQLite database file is created 0600 before SQLite creates it (umask's 0644)."""
    prefix = "sqlite:///"
    if url.startswith(prefix) and ":memory:" not in url:
        path = Path(url[len(prefix) :].split("?", 1)[0])
        if path.parent.is_dir():
            private_file(path)


def discover_routers() -> list:
    """The ``router`` of every module in ``app/routes`` (alphabetical, so order is stable)."""
    routers = []
    for info in sorted(pkgutil.iter_modules(app.routes.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"app.routes.{info.name}")
        router = getattr(module, "router", None)
        if router is not None:
            routers.append(router)
    return routers


def _wants_html(request: Request) -> bool:
    path = request.url.path
    if "/api/" in path or path.endswith(".csv") or path.endswith(".json"):
        return False
    if "text/html" not in request.headers.get("accept", ""):
        return False
    # a page, or a browser's form post (a refused CSRF token, an unknown collaborator)
    form = request.headers.get("content-type", "").startswith(
        ("application/x-www-form-urlencoded", "multipart/form-data")
    )
    return request.method == "GET" or (request.method == "POST" and form)


def _validation_message(exc: RequestValidationError) -> str:
    parts = []
    for err in exc.errors():
        where = ".".join(str(p) for p in err.get("loc", ()) if p not in ("body", "query", "path"))
        parts.append(f"{where or 'request'}: {err.get('msg', 'invalid')}")
    return "invalid request: " + "; ".join(parts)


#: An error message longer than this is cut (a huge input must never come back whole).
MESSAGE_MAX = 500


def _short(message: str) -> str:
    return message if len(message) <= MESSAGE_MAX else message[: MESSAGE_MAX - 1] + "…"


def _add_error_handlers(web: FastAPI) -> None:
    @web.exception_handler(StudyError)
    async def _study_error(request: Request, exc: StudyError) -> Response:
        if _wants_html(request):
            return templates.TemplateResponse(
                request,
                "error.html",
                {"message": _short(exc.message), "status": exc.status},
                status_code=exc.status,
            )
        return JSONResponse({"detail": _short(exc.message)}, status_code=exc.status)

    @web.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> Response:
        return JSONResponse({"detail": _short(_validation_message(exc))}, status_code=422)

    @web.exception_handler(NotLoggedIn)
    async def _login(request: Request, exc: NotLoggedIn) -> Response:
        if _wants_html(request):
            return RedirectResponse(f"/admin/login?next={request.url.path}", status_code=303)
        return JSONResponse(
            {"detail": "log in as an experimenter first (/admin/login)"}, status_code=401
        )

    @web.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> Response:
        message = _short(exc.detail) if isinstance(exc.detail, str) else "request failed"
        if exc.status_code == 404 and message == "Not Found":
            message = f"nothing at {request.url.path}"
        if _wants_html(request):
            return templates.TemplateResponse(
                request,
                "error.html",
                {"message": message, "status": exc.status_code},
                status_code=exc.status_code,
            )
        return JSONResponse({"detail": message}, status_code=exc.status_code, headers=exc.headers)

    @web.exception_handler(OverflowError)
    async def _too_large(request: Request, exc: OverflowError) -> Response:
        # an id or number beyond what the database stores (e.g. /studies/99999999999999999999)
        return JSONResponse(
            {"detail": "invalid request: a number in the request is out of range"},
            status_code=422,
        )

    @web.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception) -> Response:
        log.exception("unexpected error on %s", request.url.path)
        return JSONResponse(
            {"detail": "internal error; the experimenter can see the log"}, status_code=500
        )

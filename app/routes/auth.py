"""Experimenter login and logout (argon2-checked password, server-side login rows).

Login is guarded as DESIGN.md "Security" asks: a CSRF token bound to a pre-login cookie
and an Origin check (``app.core.csrf``), attempts limited per client address and per
username from one address (429 with Retry-After; ``app.core.limits.LoginLimiter``),
argon2 checks run a few at a time, and an unknown username costs the same hash as a
wrong password.
"""

from __future__ import annotations

from typing import Annotated

from anyio import to_thread
from fastapi import APIRouter, Depends, Form, Request
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response

from app.core.csrf import csrf_protect, login_form_token, set_login_cookie
from app.core.limits import retry_after
from app.core.sessions import (
    clear_session_cookie,
    close_session,
    open_session,
    request_secret,
    set_session_cookie,
)
from app.core.text import Text
from app.deps import DbSession, templates
from app.services.studies import authenticate

router = APIRouter(tags=["auth"], dependencies=[Depends(csrf_protect)])


def _safe_next(target: str) -> str:
    """Only redirect within this site (no open redirect)."""
    return target if target.startswith("/") and not target.startswith("//") else "/admin"


@router.get("/", include_in_schema=False)
def home() -> RedirectResponse:
    """The site root leads experimenters to their studies."""
    return RedirectResponse("/admin", status_code=303)


def _login_form(request: Request, next: str, error: str | None, status: int = 200) -> Response:
    token, fresh = login_form_token(request)
    request.state.csrf_token = token
    response = templates.TemplateResponse(
        request, "admin/login.html", {"next": _safe_next(next), "error": error}, status_code=status
    )
    if fresh:
        set_login_cookie(response, fresh, request.app.state.settings)
    return response


@router.get("/admin/login", response_class=HTMLResponse)
def login_page(request: Request, next: str = "/admin") -> Response:
    """The login form."""
    return _login_form(request, next, None)


@router.post("/admin/login")
async def login(
    request: Request,
    db: DbSession,
    username: Annotated[Text, Form(max_length=200)],
    password: Annotated[str, Form(max_length=1000)],
    next: Annotated[Text, Form(max_length=2000)] = "/admin",
) -> Response:
    """Check the password; on success a new login row and its cookie.

    ``async``: a login waiting for a hash slot waits on the event loop, holding no thread.
    """
    address = request.client.host if request.client else "unknown"
    wait = request.app.state.login_limiter.attempt(address, username)
    if wait:
        headers = {"Retry-After": retry_after(wait)}
        message = f"too many login attempts; try again in {headers['Retry-After']} s"
        if "text/html" in request.headers.get("accept", ""):
            response = _login_form(request, next, message, status=429)
            response.headers.update(headers)
            return response
        return JSONResponse({"detail": message}, status_code=429, headers=headers)
    user = await request.app.state.hash_slots.run(authenticate, db, username, password)
    if user is None:
        return _login_form(request, next, "Wrong username or password.", status=401)
    request.app.state.login_limiter.succeeded(address, username)
    settings = request.app.state.settings
    secret = await to_thread.run_sync(open_session, db, user, settings)  # (a DB write)
    response = RedirectResponse(_safe_next(next), status_code=303)
    set_session_cookie(response, secret, settings)
    return response


@router.post("/admin/logout")
def logout(request: Request, db: DbSession) -> RedirectResponse:
    """End this login: its row is deleted, so the cookie is worthless even if kept."""
    close_session(db, request_secret(request))
    response = RedirectResponse("/admin/login", status_code=303)
    clear_session_cookie(response, request.app.state.settings)
    return response

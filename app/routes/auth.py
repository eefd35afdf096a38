"""Experimenter login and logout (argon2-checked password, signed session cookie)."""

from __future__ import annotations

from fastapi import APIRouter, Form, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response

from app.deps import DbSession, templates
from app.services.studies import authenticate

router = APIRouter(tags=["auth"])


def _safe_next(target: str) -> str:
    """Only redirect within this site (no open redirect)."""
    return target if target.startswith("/") and not target.startswith("//") else "/admin"


@router.get("/", include_in_schema=False)
def home() -> RedirectResponse:
    """The site root leads experimenters to their studies."""
    return RedirectResponse("/admin", status_code=303)


@router.get("/admin/login", response_class=HTMLResponse)
def login_page(request: Request, next: str = "/admin") -> HTMLResponse:
    """The login form."""
    return templates.TemplateResponse(
        request, "admin/login.html", {"next": _safe_next(next), "error": None}
    )


@router.post("/admin/login")
def login(
    request: Request,
    db: DbSession,
    username: str = Form(...),
    password: str = Form(...),
    next: str = Form("/admin"),
) -> Response:
    """Check the password; on success the session cookie carries the experimenter id."""
    user = authenticate(db, username, password)
    if user is None:
        return templates.TemplateResponse(
            request,
            "admin/login.html",
            {"next": _safe_next(next), "error": "Wrong username or password."},
            status_code=401,
        )
    request.session.clear()
    request.session["experimenter_id"] = user.id
    return RedirectResponse(_safe_next(next), status_code=303)


@router.post("/admin/logout")
def logout(request: Request) -> RedirectResponse:
    """Forget the login."""
    request.session.clear()
    return RedirectResponse("/admin/login", status_code=303)

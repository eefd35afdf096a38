"""CSRF defence of experimenter requests: a token bound to the login, and an Origin check.

Every state-changing experimenter request (POST, PUT, PATCH, DELETE under ``/admin``,
login and logout included) must

- carry the page's token, as the form field ``csrf_token`` or the header ``X-CSRF-Token``
  (the JSON calls of admin.js); and
- come from this site: its ``Origin`` (or, without one, its ``Referer``) must be the
  origin of ``public_url`` (or, with none configured, of the address the request was sent
  to). A request with neither header is not from a browser form (scripts, the command
  line): the token alone decides.

The token is an HMAC (the server's secret key) of the login's cookie secret, so it needs
no storage and dies with the login. Before a login there is no session: the login page
sets a random ``dualguide_login`` cookie and its form carries the HMAC of that
(double-submit), so a foreign site cannot log a browser into its own account either.

Routes opt in with ``dependencies=[Depends(csrf_protect)]`` on their router; a test walks
the app's routes and fails for any state-changing ``/admin`` route without it.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from urllib.parse import urlsplit

from fastapi import Request, Response

from app.core.config import Settings
from app.core.errors import Forbidden
from app.core.sessions import SESSION_COOKIE

#: The pre-login cookie the login form's token is bound to.
LOGIN_COOKIE = "dualguide_login"
FORM_FIELD = "csrf_token"
HEADER = "x-csrf-token"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


def token_for(secret_key: str, bound_to: str, purpose: str = "session") -> str:
    """The CSRF token of one login (or pre-login) cookie value."""
    mac = hmac.new(secret_key.encode(), f"{purpose}:{bound_to}".encode(), hashlib.sha256)
    return mac.hexdigest()


def session_token(request: Request) -> str:
    """The token the pages of the current login carry ("" when not logged in)."""
    secret = request.cookies.get(SESSION_COOKIE)
    if not secret:
        return ""
    return token_for(request.app.state.settings.secret_key, secret)


def login_form_token(request: Request) -> tuple[str, str | None]:
    """The login form's token, and the new pre-login cookie value when the browser has none."""
    settings: Settings = request.app.state.settings
    bound = request.cookies.get(LOGIN_COOKIE) or ""
    fresh = None
    if not 20 <= len(bound) <= 100:
        bound = fresh = secrets.token_urlsafe(24)
    return token_for(settings.secret_key, bound, "login"), fresh


def set_login_cookie(response: Response, value: str, settings: Settings) -> None:
    """Give the browser the pre-login cookie the login form's token is bound to."""
    response.set_cookie(
        LOGIN_COOKIE,
        value,
        max_age=3600,
        httponly=True,
        samesite="lax",
        secure=settings.secure_cookies,
        path="/admin",
    )


def origin_of(url: str) -> str:
    """``scheme://host[:port]`` of a URL (lower case), "" when it has none."""
    parts = urlsplit(url.strip())
    if not parts.scheme or not parts.netloc:
        return ""
    return f"{parts.scheme.lower()}://{parts.netloc.lower()}"


def expected_origin(request: Request) -> str:
    """The origin this site's pages are served from."""
    settings: Settings = request.app.state.settings
    if settings.public_url:
        return origin_of(settings.public_url)
    host = request.headers.get("host", "")
    return f"{request.url.scheme}://{host.lower()}"


def check_origin(request: Request) -> None:
    """Forbidden unless the request's Origin (or Referer) is this site's."""
    origin = request.headers.get("origin")
    if origin is None:
        referer = request.headers.get("referer")
        if referer is None:
            return
        origin = origin_of(referer)
    if origin.strip().lower() != expected_origin(request):
        raise Forbidden(
            "cross-site request refused: it does not come from this site's pages "
            "(Origin/Referer mismatch; behind a proxy, set DUALGUIDE_PUBLIC_URL)"
        )


async def _given_token(request: Request) -> str:
    token = request.headers.get(HEADER)
    if token:
        return token
    kind = request.headers.get("content-type", "")
    if kind.startswith(("application/x-www-form-urlencoded", "multipart/form-data")):
        value = (await request.form()).get(FORM_FIELD)
        return value if isinstance(value, str) else ""
    return ""


async def csrf_protect(request: Request) -> None:
    """Router dependency: a state-changing request needs this site's origin and the token."""
    if request.method in SAFE_METHODS:
        return
    check_origin(request)
    settings: Settings = request.app.state.settings
    if request.url.path == "/admin/login":
        bound = request.cookies.get(LOGIN_COOKIE, "")
        expected = token_for(settings.secret_key, bound, "login") if bound else ""
        again = "reload the login page and try again"
    else:
        expected = session_token(request)
        again = "reload the page and try again"
    given = await _given_token(request)
    if not expected or not given or not hmac.compare_digest(given, expected):
        if not expected and request.url.path != "/admin/login":
            return  # not logged in: the route's login check answers 401 / the login page
        raise Forbidden(f"missing or wrong CSRF token; {again}")

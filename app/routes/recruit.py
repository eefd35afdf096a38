"""The public study link ``/s/<slug>`` (online recruitment, :mod:`app.services.recruit`)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import RedirectResponse

from app.core.errors import Invalid
from app.db import session_scope
from app.routes.participants import WRITES
from app.services import recruit

router = APIRouter(tags=["recruitment"])

#: how long a browser keeps its recruitment cookie (longer than any online study runs)
BROWSER_COOKIE_AGE_S = 180 * 24 * 3600


def _one_param(request: Request, name: str) -> str | None:
    """The query parameter ``name`` (None if absent); Invalid if the link repeats it."""
    values = request.query_params.getlist(name)
    if len(values) > 1:
        raise Invalid(f"the link gives {name} {len(values)} times; it may be given only once")
    return values[0] if values else None


@router.get("/s/{slug}")
def public_study_link(slug: str, request: Request) -> RedirectResponse:
    """Send the visitor to their participant link (the next free slot, or theirs again).

    The recruiter's id comes in the query string under the study's name for it
    (``?PROLIFIC_PID=...``, once: 422 for an id given twice or not an id); 409 once the
    study is full, 404 for an unknown study, 403 for a known id from another browser than
    the one that got its slot (the browser cookie is set here, ``recruit.BROWSER_COOKIE``),
    unless the study trusts its ids.
    """
    settings = request.app.state.settings
    browser = recruit.browser_cookie(request.cookies.get(recruit.BROWSER_COOKIE))
    with WRITES, session_scope(request.app.state.sessions) as db:
        study = recruit.study_by_slug(db, slug)
        external_id = _one_param(request, recruit.id_param(study))
        participant = recruit.assign(db, study, external_id, browser, settings.recruit_hold_s)
        token = participant.token
    response = RedirectResponse(f"/p/{token}", status_code=303)
    response.set_cookie(
        recruit.BROWSER_COOKIE,
        browser,
        max_age=BROWSER_COOKIE_AGE_S,
        httponly=True,
        samesite="lax",
        secure=settings.secure_cookies,
        path="/s/",
    )
    return response

"""The public study link ``/s/<slug>`` (online recruitment, :mod:`app.services.recruit`)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import RedirectResponse

from app.db import session_scope
from app.routes.participants import WRITES
from app.services import recruit

router = APIRouter(tags=["recruitment"])


@router.get("/s/{slug}")
def public_study_link(slug: str, request: Request) -> RedirectResponse:
    """Send the visitor to their participant link (the next free slot, or theirs again).

    The recruiter's id comes in the query string under the study's name for it
    (``?PROLIFIC_PID=...``); 409 once the study is full, 404 for an unknown study.
    """
    with WRITES, session_scope(request.app.state.sessions) as db:
        study = recruit.study_by_slug(db, slug)
        external_id = request.query_params.get(recruit.id_param(study))
        participant = recruit.assign(db, study, external_id)
        token = participant.token
    return RedirectResponse(f"/p/{token}", status_code=303)

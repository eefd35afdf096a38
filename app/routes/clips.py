"""Query clips, served only to the participant whose query it is (never by a file path).

A clip is a file of the clips folder, or, drawn by a worker on another machine (Ray
executor), a row of ``stored_clip``.
"""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request
from fastapi.responses import FileResponse, Response

from app.core.config import Settings
from app.core.errors import NotFound
from app.deps import DbSession, get_settings
from app.models import Query, StoredClip
from app.services import flow

router = APIRouter(tags=["clips"])


@router.get("/p/{token}/clips/{query_id}/{which}.mp4")
def clip(
    token: str,
    query_id: int,
    which: str,
    request: Request,
    db: DbSession,
    settings: Settings = Depends(get_settings),
) -> Response:
    """The clip ``a`` or ``b`` of one of this participant's queries (H.264 MP4)."""
    participant = flow.participant_by_token(db, token)
    query = db.get(Query, query_id)
    if query is None or query.trial.participant_id != participant.id or which not in ("a", "b"):
        raise NotFound("no such clip for this participant")
    rel = query.clip_path if which == "a" else query.clip_path_b
    if not rel:
        raise NotFound("no such clip for this participant")
    headers = {"Cache-Control": "private, max-age=3600"}
    root = settings.clips_dir.resolve()
    path = (root / rel).resolve()
    if root in path.parents and path.is_file():
        return FileResponse(path, media_type="video/mp4", headers=headers)
    stored = db.get(StoredClip, rel)  # drawn on another machine (Ray executor)
    if stored is None:
        raise NotFound("this clip is not available")
    return Response(stored.data, media_type="video/mp4", headers=headers)

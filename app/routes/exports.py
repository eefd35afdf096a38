"""CSV downloads of a study (login required)."""

from __future__ import annotations

from fastapi import APIRouter, Depends
from fastapi.responses import Response

from app.deps import DbSession, require_experimenter
from app.models import Experimenter
from app.services.access import study_for
from app.services.exports import export_csv

router = APIRouter(tags=["exports"])


@router.get("/admin/studies/{study_id}/export/{what}.csv")
def export(
    study_id: int,
    what: str,
    db: DbSession,
    user: Experimenter = Depends(require_experimenter),
) -> Response:
    """``survey``, ``responses`` or ``trials`` of one study as CSV (formulas neutralised)."""
    study = study_for(db, study_id, user)
    text = export_csv(db, what, study.id)
    filename = f"study{study.id}-{what}.csv"
    return Response(
        text,
        media_type="text/csv; charset=utf-8",
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )

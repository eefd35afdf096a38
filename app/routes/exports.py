"""Downloads of a study (login required): its CSV exports and its configuration (study.json)."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import JSONResponse, Response

from app.deps import DbSession, LoggedIn
from app.services.access import study_for
from app.services.exports import export_csv
from app.services.studies import study_document

router = APIRouter(tags=["exports"])


@router.get("/admin/studies/{study_id}/export/{what}.csv")
def export(
    study_id: int,
    what: str,
    db: DbSession,
    user: LoggedIn,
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


@router.get("/admin/studies/{study_id}/export/study.json")
def export_study_file(
    study_id: int,
    db: DbSession,
    user: LoggedIn,
) -> Response:
    """The study's configuration in the schema ``dualguide study create --file`` reads.

    Everything needed to run the study again: task, guidance type, conditions with their
    budgets and complete parameters, instructions, participants, seed, recruitment and
    catch settings, and the code version that serves it.
    """
    from app.core.version import code_version

    study = study_for(db, study_id, user)  # 404 for another experimenter's study
    document = {**study_document(study), "code_version": code_version()}
    return JSONResponse(
        document,
        headers={"Content-Disposition": f'attachment; filename="study{study.id}.json"'},
    )

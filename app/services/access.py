"""Which experimenter may see which study: its owner and the collaborators the owner added.

Another experimenter gets 404 for the study, its participants, exports and analysis, as
for a study that does not exist (an id tells nothing). A study without an owner (made
on the command line, or before owners existed) is seen by every experimenter.
"""

from __future__ import annotations

from sqlalchemy import or_, select
from sqlalchemy.orm import Session

from app.core.errors import Conflict, Forbidden, NotFound
from app.models import Experimenter, Participant, Study, StudyCollaborator


def _visible(user: Experimenter):  # noqa: ANN202 (an SQL expression)
    shared = select(StudyCollaborator.study_id).where(StudyCollaborator.experimenter_id == user.id)
    return or_(Study.owner_id.is_(None), Study.owner_id == user.id, Study.id.in_(shared))


def visible_studies(db: Session, user: Experimenter) -> list[Study]:
    """The studies ``user`` may open, newest first."""
    return list(db.scalars(select(Study).where(_visible(user)).order_by(Study.id.desc())))


def study_for(db: Session, study_id: int, user: Experimenter) -> Study:
    """The study with this id if ``user`` may open it, else NotFound."""
    study = db.scalar(select(Study).where(Study.id == study_id, _visible(user)))
    if study is None:
        raise NotFound(f"no study with id {study_id}")
    return study


def participant_for(db: Session, participant_id: int, user: Experimenter) -> Participant:
    """The participant with this id if ``user`` may open their study, else NotFound."""
    participant = db.get(Participant, participant_id)
    if participant is None:
        raise NotFound(f"no participant with id {participant_id}")
    try:
        study_for(db, participant.study_id, user)
    except NotFound:
        raise NotFound(f"no participant with id {participant_id}") from None
    return participant


def collaborators(db: Session, study: Study) -> list[Experimenter]:
    """The experimenters the owner added to ``study``, by username."""
    stmt = (
        select(Experimenter)
        .join(StudyCollaborator, StudyCollaborator.experimenter_id == Experimenter.id)
        .where(StudyCollaborator.study_id == study.id)
        .order_by(Experimenter.username)
    )
    return list(db.scalars(stmt))


def add_collaborator(db: Session, study: Study, user: Experimenter, username: str) -> Experimenter:
    """Let experimenter ``username`` see and run ``study`` (only its owner may)."""
    if study.owner_id is not None and study.owner_id != user.id:
        raise Forbidden("only the study's owner can add collaborators")
    other = db.scalar(select(Experimenter).where(Experimenter.username == username.strip()))
    if other is None:
        raise NotFound("no experimenter with that username")
    if other.id == study.owner_id or other in collaborators(db, study):
        raise Conflict(f"{other.username} can already open this study")
    db.add(StudyCollaborator(study_id=study.id, experimenter_id=other.id))
    db.flush()
    return other

"""Online recruitment: one public study link that hands out participant slots.

``/s/<slug>?PROLIFIC_PID=abc`` (the id's name is the study's ``external_id_param``:
``PROLIFIC_PID``, ``workerId``, ...) assigns the next free participant slot, in the order
of participant numbers, so counterbalancing stays as it was planned (participant ``n``
gets order ``n``). The same external id always leads back to the same slot (a person who
reloads or returns later continues where they were); a new one gets the next slot. A
visit without an id gets a slot too, but cannot be recognized when it returns.

The cap: at most ``recruit_cap`` participants are assigned through the link; beyond the
study's pre-made slots new ones are added (the next numbers, so their orders continue the
counterbalancing). Without a cap the link hands out only the study's slots.
"""

from __future__ import annotations

import re

from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.models import Participant, Study, utcnow
from app.services.errors import Conflict, Invalid, NotFound
from app.services.studies import add_participants
from app.status import Phase

#: the recruiter's id name when the study sets none (Prolific's)
DEFAULT_ID_PARAM = "PROLIFIC_PID"
_EXTERNAL_ID = re.compile(r"[A-Za-z0-9_.:@-]{1,200}")


class StudyFull(Conflict):
    """The public link has assigned as many participants as the experimenter allows."""


def study_by_slug(db: Session, slug: str) -> Study:
    """The study with public link ``/s/<slug>``, or NotFound."""
    study = db.scalar(select(Study).where(Study.slug == slug))
    if study is None:
        raise NotFound(f"no study at /s/{slug}; check the address you were given")
    return study


def id_param(study: Study) -> str:
    """The query-string name of the recruiter's id for this study."""
    return study.external_id_param or DEFAULT_ID_PARAM


def check_external_id(value: str | None) -> str | None:
    """A recruiter's id as given (None if absent), or Invalid if it is not an id."""
    if value is None or value == "":
        return None
    if not _EXTERNAL_ID.fullmatch(value):
        raise Invalid("the participant id in the link must be 1-200 letters, digits or _ . : @ -")
    return value


def recruited_count(db: Session, study: Study) -> int:
    """How many participants the public link has assigned."""
    return db.scalar(
        select(func.count())
        .select_from(Participant)
        .where(Participant.study_id == study.id, Participant.recruited_at.is_not(None))
    )


def cap_of(study: Study) -> int:
    """The most participants the public link assigns (without a cap: the study's slots)."""
    return study.recruit_cap if study.recruit_cap is not None else len(study.participants)


def assign(db: Session, study: Study, external_id: str | None) -> Participant:
    """The participant slot of this visitor: theirs if the id is known, else the next free.

    StudyFull once the cap is reached. The caller commits; a concurrent assignment of the
    same new id loses on the unique (study, external id) and is answered with the winner's.
    """
    external_id = check_external_id(external_id)
    if external_id is not None:
        known = _by_external_id(db, study, external_id)
        if known is not None:
            return known
    if recruited_count(db, study) >= cap_of(study):
        raise StudyFull(f"study {study.name!r} is full; thank you for your interest")
    slot = db.scalar(
        select(Participant)
        .where(
            Participant.study_id == study.id,
            Participant.recruited_at.is_(None),
            Participant.external_id.is_(None),
            Participant.phase == Phase.INSTRUCTIONS,
        )
        .order_by(Participant.number)
        .limit(1)
    )
    if slot is None:
        slot = add_participants(db, study, 1)[0]
    slot.recruited_at = utcnow()
    slot.external_id = external_id
    try:
        with db.begin_nested():
            db.flush()
    except IntegrityError:
        known = _by_external_id(db, study, external_id) if external_id else None
        if known is None:
            raise
        return known
    return slot


def _by_external_id(db: Session, study: Study, external_id: str) -> Participant | None:
    return db.scalar(
        select(Participant).where(
            Participant.study_id == study.id, Participant.external_id == external_id
        )
    )


def public_link(base_url: str, study: Study) -> str | None:
    """The study's public recruitment link (with its id placeholder), if it has a slug."""
    if not study.slug:
        return None
    return f"{base_url.rstrip('/')}/s/{study.slug}?{id_param(study)}={{{id_param(study)}}}"

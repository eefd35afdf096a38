"""Online recruitment: one public study link that hands out participant slots.

``/s/<slug>?PROLIFIC_PID=abc`` (the id's name is the study's ``external_id_param``:
``PROLIFIC_PID``, ``workerId``, ...) assigns the next free participant slot, in the order
of participant numbers, so counterbalancing stays as it was planned (participant ``n``
gets order ``n``). The same external id leads back to the same slot (a person who
reloads or returns later continues where they were); a new one gets the next slot. A
visit without an id gets a slot too, but cannot be recognized when it returns.

An id is not a password: whoever knows someone's recruiter id could otherwise open their
participant link. So a returning id reaches its slot only from the browser that got it
(the cookie ``dualguide_recruit``, set at the first visit: HttpOnly, SameSite=Lax, Secure
when configured; the slot keeps its SHA-256); from another browser the visit is refused
(:class:`OtherBrowser`, 403, without the link), unless the study trusts its recruiter's
ids (``Study.trust_external_ids``: the recruiter signs its links, or the lab hands out the
ids itself).

Slots the link handed out whose participant never pressed Start are given back after
``Settings.recruit_hold_s`` (:func:`release_unstarted`): their id, browser and link token
are cleared and replaced (the old link no longer opens), and the next visitor gets them.
A slot whose participant link was opened without the public link (a direct link an
experimenter sent) is never handed out.

The cap: at most ``recruit_cap`` participants are assigned through the link; beyond the
study's pre-made slots new ones are added (the next numbers, so their orders continue the
counterbalancing). Without a cap the link hands out only the study's slots.
"""

from __future__ import annotations

import hashlib
import re
import secrets
from datetime import datetime, timedelta

from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.core.errors import Conflict, Forbidden, Invalid, NotFound
from app.core.security import new_token
from app.models import Participant, Study, utcnow
from app.services.studies import add_participants
from app.status import Phase

#: the recruiter's id name when the study sets none (Prolific's)
DEFAULT_ID_PARAM = "PROLIFIC_PID"
_EXTERNAL_ID = re.compile(r"[A-Za-z0-9_.:@-]{1,200}")
#: the cookie that tells the browser of a public-link visit (a random value)
BROWSER_COOKIE = "dualguide_recruit"
_BROWSER = re.compile(r"[A-Za-z0-9_-]{32,64}")


class StudyFull(Conflict):
    """The public link has assigned as many participants as the experimenter allows."""


class OtherBrowser(Forbidden):
    """A known recruiter id from a browser other than the one that got its slot."""


def browser_cookie(value: str | None) -> str:
    """The visitor's browser cookie: theirs if well formed, else a new random one."""
    if value and _BROWSER.fullmatch(value):
        return value
    return secrets.token_urlsafe(32)


def browser_hash(cookie: str) -> str:
    """What a slot keeps of its browser's cookie (SHA-256, hex)."""
    return hashlib.sha256(cookie.encode()).hexdigest()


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


def assign(
    db: Session,
    study: Study,
    external_id: str | None,
    browser: str,
    hold_s: float | None = None,
) -> Participant:
    """The participant slot of this visitor: theirs if the id is known, else the next free.

    browser: the visitor's browser cookie (:func:`browser_cookie`); a known id from
    another browser is OtherBrowser unless the study trusts its ids. hold_s: slots handed
    out longer ago than this and never started are given back first
    (:func:`release_unstarted`; None: none). StudyFull once the cap is reached. The
    caller commits; a concurrent assignment of the same new id loses on the unique
    (study, external id) and is answered with the winner's.
    """
    external_id = check_external_id(external_id)
    seen = browser_hash(browser)
    if hold_s is not None:
        release_unstarted(db, study, hold_s)
    if external_id is not None:
        known = _by_external_id(db, study, external_id)
        if known is not None:
            return _returning(study, known, seen)
    if recruited_count(db, study) >= cap_of(study):
        raise StudyFull(f"study {study.name!r} is full; thank you for your interest")
    slot = db.scalar(
        select(Participant)
        .where(
            Participant.study_id == study.id,
            Participant.recruited_at.is_(None),
            Participant.external_id.is_(None),
            Participant.opened_at.is_(None),  # a direct link already opened: someone's
            Participant.phase == Phase.INSTRUCTIONS,
        )
        .order_by(Participant.number)
        .limit(1)
    )
    if slot is None:
        slot = add_participants(db, study, 1)[0]
    slot.recruited_at = utcnow()
    slot.external_id = external_id
    slot.recruit_browser = seen
    try:
        with db.begin_nested():
            db.flush()
    except IntegrityError:
        known = _by_external_id(db, study, external_id) if external_id else None
        if known is None:
            raise
        return _returning(study, known, seen)
    return slot


def _returning(study: Study, slot: Participant, seen: str) -> Participant:
    """The slot of a returning id, if this browser got it (or the study trusts its ids)."""
    if study.trust_external_ids or (
        slot.recruit_browser is not None and secrets.compare_digest(slot.recruit_browser, seen)
    ):
        return slot
    raise OtherBrowser(
        "this participant id has already started the study in another browser; please "
        "continue there, or contact the researchers if you cannot"
    )


def release_unstarted(
    db: Session, study: Study, hold_s: float, now: datetime | None = None
) -> list[Participant]:
    """Give back the public-link slots handed out over ``hold_s`` ago and never started.

    Each loses its id, its browser and its link token (a new one replaces it, so the old
    link no longer opens and two people never share a slot); the next visitors get them.
    """
    cutoff = (now or utcnow()) - timedelta(seconds=hold_s)
    stale = list(
        db.scalars(
            select(Participant).where(
                Participant.study_id == study.id,
                Participant.recruited_at.is_not(None),
                Participant.recruited_at < cutoff,
                Participant.started_at.is_(None),
                Participant.phase == Phase.INSTRUCTIONS,
            )
        )
    )
    for slot in stale:
        slot.recruited_at = slot.external_id = slot.recruit_browser = slot.opened_at = None
        slot.token = new_token()
    if stale:
        db.flush()
    return stale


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

"""A participant's flow, decided on the server (oTree style): instructions -> trials -> survey.

``participant_state`` is the single source of what the participant's page shows; a
reload or a new tab asks it again and lands in the same place. Every change goes through
a function here that checks the phase first, so a stale page cannot skip ahead.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.models import Participant, Query, Response, SurveyAnswer, Trial, utcnow
from app.services import protocol
from app.services.errors import Conflict, Invalid, NotFound

FINISHED = ("done", "failed")
#: Trial states in which its stored, unanswered query is shown and may be answered.
OPEN = ("running", "queued", "paused")


def participant_by_token(db: Session, token: str) -> Participant:
    """The participant owning ``token``, or NotFound (the same for any unknown token)."""
    participant = db.scalar(select(Participant).where(Participant.token == token))
    if participant is None:
        raise NotFound("unknown participant link; check the address you were given")
    return participant


def current_trial(participant: Participant) -> Trial | None:
    """The trial the participant is on (None before and after the trials)."""
    if participant.phase != "trial":
        return None
    return participant.trials[participant.current_position]


def pending_query(db: Session, trial: Trial) -> Query | None:
    """The trial's oldest unanswered query (the robot is stopped on it), if any."""
    return db.scalar(
        select(Query)
        .outerjoin(Response)
        .where(Query.trial_id == trial.id, Response.id.is_(None))
        .order_by(Query.seq)
        .limit(1)
    )


def view_of(participant: Participant) -> str:
    """Which page the participant is on."""
    trial = current_trial(participant)
    if trial is not None and trial.status in FINISHED:
        return "trial_done"
    return participant.phase


def clip_url(token: str, query: Query, which: str = "a") -> str:
    """The participant-scoped address of a query clip."""
    return f"/p/{token}/clips/{query.id}/{which}.mp4"


def participant_state(db: Session, participant: Participant) -> dict[str, Any]:
    """What the participant's page shows now (also the bot's view); marks queries shown."""
    study = participant.study
    state: dict[str, Any] = {
        "phase": view_of(participant),
        "guidance": study.guidance,
        "task": study.task,
        "n_trials": len(participant.trials),
        "trial": None,
        "query": None,
        "reward": None,
    }
    trial = current_trial(participant)
    if trial is None:
        return state
    if trial.status == "paused":  # the participant is back: resume the robot
        trial.status = "queued"
        db.flush()
    # counted in SQL: a page polls this every 0.35 s, and a long trial has hundreds of queries
    asked, answered = db.execute(
        select(func.count(Query.id), func.count(Response.id))
        .select_from(Query)
        .outerjoin(Response)
        .where(Query.trial_id == trial.id)
    ).one()
    # A stored query stays answerable while its worker restarts (queued / paused): the
    # restarted learner finds the answer in the database when it reaches that query.
    query = pending_query(db, trial) if trial.status in OPEN else None
    latest = db.scalar(
        select(Query)
        .where(Query.trial_id == trial.id, Query.clip_path.is_not(None))
        .order_by(Query.seq.desc())
        .limit(1)
    )
    if query is not None:
        waiting = "person"
    elif trial.status == "queued":
        waiting = "queue"
    elif trial.status in FINISHED:
        waiting = "nobody"
    else:
        waiting = "robot"
    state["trial"] = {
        "number": trial.position + 1,
        "status": trial.status,
        "steps_done": trial.steps_done,
        "total_steps": trial.total_steps,
        "unit": protocol.budget_unit(study.guidance),
        "queries_asked": asked,
        "queries_answered": answered,
        "waiting_on": waiting,
        "latest_clip": clip_url(participant.token, latest) if latest else None,
        "error": "the robot could not finish this trial" if trial.status == "failed" else None,
    }
    if query is not None:
        if query.shown_at is None:
            query.shown_at = utcnow()
            db.flush()
        clips = [clip_url(participant.token, query, "a")]
        if query.clip_path_b:
            clips.append(clip_url(participant.token, query, "b"))
        state["query"] = {
            "id": query.id,
            "seq": query.seq,
            "kind": query.kind,
            "clips": clips,
            "keys": list(protocol.KEYS[study.guidance]),
            "abstract_state": query.abstract_state,
            "hint": (query.info or {}).get("hint"),
            "features": _features(query),
        }
    if trial.status == "done" and study.guidance == "preference":
        state["reward"] = {"feature_names": trial.feature_names or [], "theta": trial.theta or []}
    return state


def start(db: Session, participant: Participant) -> None:
    """Leave the instructions and queue the first trial."""
    if participant.phase != "instructions":
        raise Conflict(f"the study has already started (now: {view_of(participant)})")
    participant.phase = "trial"
    participant.current_position = 0
    participant.started_at = utcnow()
    participant.trials[0].status = "queued"
    db.flush()


def advance(db: Session, participant: Participant) -> None:
    """After a finished trial: on to the next trial, or to the survey after the last."""
    if view_of(participant) != "trial_done":
        raise Conflict("the current trial is not finished yet")
    if participant.current_position + 1 < len(participant.trials):
        participant.current_position += 1
        participant.trials[participant.current_position].status = "queued"
    else:
        participant.phase = "survey"
    db.flush()


def answer(db: Session, participant: Participant, query_id: int, key: str) -> Response:
    """Commit the participant's key for one of their own pending queries."""
    keys = protocol.KEYS[participant.study.guidance]
    query = db.get(Query, query_id)
    if query is None or query.trial.participant_id != participant.id:
        raise NotFound(f"no query {query_id} for this participant")
    if not isinstance(key, str) or key.upper() not in keys:
        shown = key[:8] + "…" if isinstance(key, str) and len(key) > 8 else key
        raise Invalid(f"key must be one of {', '.join(keys)} (got {shown!r})")
    if query.response is not None:
        raise Conflict(f"query {query_id} has already been answered")
    trial = current_trial(participant)
    if trial is None or query.trial_id != trial.id or trial.status not in OPEN:
        raise Conflict(f"query {query_id} is not open any more")
    key = key.upper()
    response = Response(query=query, answer=keys[key], key=key, answered_at=utcnow())
    db.add(response)
    db.flush()
    return response


class Rating(BaseModel):
    """One 1-5 survey rating for one trial (trial numbers start at 1)."""

    trial: int
    question: str
    value: int = Field(ge=1, le=5)


class SurveySubmission(BaseModel):
    """The whole post-completion survey: every question for every trial, and a comment."""

    ratings: list[Rating]
    comment: str = Field(default="", max_length=5000)


def submit_survey(db: Session, participant: Participant, survey: SurveySubmission) -> None:
    """Store the survey (all or nothing) and finish the participant."""
    if participant.phase != "survey":
        raise Conflict(f"the survey is not open (now: {view_of(participant)})")
    codes = [q.code for q in protocol.survey_questions(participant.study.guidance)]
    expected = {(t.position + 1, c) for t in participant.trials for c in codes}
    given = [(r.trial, r.question) for r in survey.ratings]
    missing = sorted(expected - set(given))
    if missing or len(given) != len(set(given)) or set(given) != expected:
        detail = f"; missing {missing}" if missing else ""
        raise Invalid(f"answer each question once for each trial (1-5){detail}")
    by_number = {t.position + 1: t for t in participant.trials}
    for r in survey.ratings:
        db.add(
            SurveyAnswer(
                participant_id=participant.id,
                trial_id=by_number[r.trial].id,
                question=r.question,
                value=r.value,
            )
        )
    db.add(SurveyAnswer(participant_id=participant.id, question="comment", text=survey.comment))
    participant.phase = "done"
    participant.finished_at = utcnow()
    db.flush()


def withdraw(db: Session, participant: Participant) -> None:
    """Stop a participant: unfinished trials are cancelled (their workers stop)."""
    if participant.phase == "withdrawn":
        raise Conflict("this participant has already been withdrawn")
    if participant.phase == "done":  # their data is complete: keep it as given
        raise Conflict("this participant has finished the study and cannot be withdrawn")
    participant.phase = "withdrawn"
    for trial in participant.trials:
        if trial.status not in FINISHED:
            trial.status = "cancelled"
            trial.worker_token = None
    db.flush()


def _features(query: Query) -> list[list[float]] | None:
    """The two segments' feature sums of a preference query (for scripted participants)."""
    info = query.info or {}
    if query.kind != "preference" or "features_a" not in info:
        return None
    return [info["features_a"], info["features_b"]]

"""A participant's flow, decided on the server (oTree style): instructions -> trials -> survey.

``participant_state`` is the single source of what the participant's page shows; a
reload or a new tab asks it again and lands in the same place. Every change goes through
a function here that checks the phase first, so a stale page cannot skip ahead.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from pydantic import BaseModel, Field
from sqlalchemy import func, or_, select
from sqlalchemy.orm import Session

from app import guidance
from app.core.errors import Conflict, Invalid, NotFound
from app.core.text import Text
from app.models import Participant, Query, Response, SurveyAnswer, Trial, utcnow
from app.services import page_state
from app.services.page_state import FINISHED, OPEN
from app.status import Phase, TrialStatus


def participant_by_token(db: Session, token: str) -> Participant:
    """The participant owning ``token``, or NotFound (the same for any unknown token)."""
    participant = db.scalar(select(Participant).where(Participant.token == token))
    if participant is None:
        raise NotFound("unknown participant link; check the address you were given")
    return participant


def current_trial(participant: Participant) -> Trial | None:
    """The trial the participant is on (None before and after the trials)."""
    if participant.phase != Phase.TRIAL:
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
        return Phase.TRIAL_DONE
    return participant.phase


def participant_state(db: Session, participant: Participant) -> dict[str, Any]:
    """What the participant's page shows now (also the bot's view); marks queries shown."""
    study = participant.study
    rows = page_state.StateRows(
        token=participant.token,
        phase=view_of(participant),
        guidance=study.guidance,
        task=study.task,
        n_trials=len(participant.trials),
    )
    trial = current_trial(participant)
    if trial is None:
        return page_state.build(rows)
    if trial.status == TrialStatus.PAUSED:  # the participant is back: resume the robot
        trial.status = TrialStatus.QUEUED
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
        select(Query.id)
        .where(
            Query.trial_id == trial.id,
            Query.clip_path.is_not(None),
            or_(Query.catch.is_(None), Query.catch.is_(False)),  # the robot's own motion
        )
        .order_by(Query.seq.desc())
        .limit(1)
    )
    if query is not None and query.shown_at is None:
        query.shown_at = utcnow()
        db.flush()
    pending = None
    if query is not None:
        pending = page_state.QueryRow(
            query.id,
            query.seq,
            query.kind,
            query.abstract_state,
            query.info,
            bool(query.clip_path_b),
        )
    reward = None
    if page_state.wants_reward(study.guidance, trial.status):
        reward = (trial.theta, trial.feature_names)
    return page_state.build(
        replace(
            rows,
            trial=page_state.TrialRow(
                trial.position, trial.status, trial.steps_done, trial.condition.budget
            ),
            asked=asked,
            answered=answered,
            latest=latest,
            pending=pending,
            reward=reward,
        )
    )


#: Trial states in which a trial started ahead still waits for its participant to arrive.
#: PAUSED: its worker was stopped while the participant was away; arriving queues it again.
ARRIVABLE = (TrialStatus.PENDING, TrialStatus.PAUSED)


def is_current(trial: Trial) -> bool:
    """Whether the trial's participant is on it now (not one started ahead of them)."""
    participant = trial.participant
    return participant.phase == Phase.TRIAL and participant.current_position == trial.position


def upcoming_trial(participant: Participant) -> Trial | None:
    """The trial the participant reaches next: the first while they read the instructions,
    the next one while they read a finished trial's result (None otherwise)."""
    if participant.phase == Phase.INSTRUCTIONS and participant.trials:
        return participant.trials[0]
    trial = current_trial(participant)
    if trial is not None and trial.status in FINISHED:
        position = trial.position + 1
        return participant.trials[position] if position < len(participant.trials) else None
    return None


def prestart(db: Session, trial: Trial | None) -> bool:
    """Queue a trial before its participant reaches it, so its first query waits for them.

    The participant's time still starts when they arrive (``started_at``, set by
    :func:`start` / :func:`advance`), so the trials export's T is theirs. The supervisor
    starts current trials before trials started ahead (``Supervisor._start_queued``).
    Whether a trial was started ahead is in the database (its position is past its
    participant's), so any web process that supervises sees it. True if it was queued now.
    """
    if trial is None or trial.status != TrialStatus.PENDING:
        return False
    if trial.participant.phase not in (Phase.INSTRUCTIONS, Phase.TRIAL):
        return False
    trial.status = TrialStatus.QUEUED
    db.flush()
    return True


def prestart_next(db: Session, finished: Trial) -> bool:
    """After ``finished`` is done: start the participant's next trial ahead (see :func:`prestart`)."""
    participant = finished.participant
    position = finished.position + 1
    if position >= len(participant.trials):
        return False
    return prestart(db, participant.trials[position])


def _arrive(trial: Trial) -> None:
    """The participant reaches ``trial``: its robot runs (if not started ahead) and T starts."""
    if trial.status in ARRIVABLE:
        trial.status = TrialStatus.QUEUED
    if trial.started_at is None:
        trial.started_at = utcnow()


def start(db: Session, participant: Participant) -> None:
    """Leave the instructions and queue the first trial (if not started ahead already)."""
    if participant.phase != Phase.INSTRUCTIONS:
        raise Conflict(f"the study has already started (now: {view_of(participant)})")
    participant.phase = Phase.TRIAL
    participant.current_position = 0
    participant.started_at = utcnow()
    _arrive(participant.trials[0])
    db.flush()


def resume(db: Session, participant: Participant) -> None:
    """The participant's key on an idle trial (a query left unanswered for
    ``query_idle_s`` stopped its worker): the trial is queued again, its page shows the
    same stored query, and its worker, started from the checkpoint, waits on it for the
    answer. Nothing happens on a trial that is not idle."""
    trial = current_trial(participant)
    if trial is not None and trial.status == TrialStatus.IDLE:
        trial.status = TrialStatus.QUEUED
        db.flush()


def advance(db: Session, participant: Participant) -> None:
    """After a finished trial: on to the next trial, or to the survey after the last."""
    if view_of(participant) != Phase.TRIAL_DONE:
        raise Conflict("the current trial is not finished yet")
    if participant.current_position + 1 < len(participant.trials):
        participant.current_position += 1
        _arrive(participant.trials[participant.current_position])
    else:
        participant.phase = Phase.SURVEY
    db.flush()


def answer(db: Session, participant: Participant, query_id: int, key: str) -> Response:
    """Commit the participant's key for one of their own pending queries."""
    keys = guidance.get(participant.study.guidance).key_answers()
    query = db.get(Query, query_id)
    if query is None or query.trial.participant_id != participant.id:
        raise NotFound(f"no query {query_id} for this participant")
    if not isinstance(key, str) or key.upper() not in keys:
        shown = key[:8] + "…" if isinstance(key, str) and len(key) > 8 else key
        raise Invalid(f"key must be one of {', '.join(keys)} (got {shown!r})")
    if query.response is not None:
        raise Conflict(f"query {query_id} has already been answered")
    trial = current_trial(participant)
    answerable = (*OPEN, TrialStatus.IDLE)  # (idle: pressed as it went idle, it resumes)
    if trial is None or query.trial_id != trial.id or trial.status not in answerable:
        raise Conflict(f"query {query_id} is not open any more")
    if trial.status == TrialStatus.IDLE:
        trial.status = TrialStatus.QUEUED
    key = key.upper()
    response = Response(query=query, answer=keys[key], key=key, answered_at=utcnow())
    db.add(response)
    db.flush()
    return response


class Rating(BaseModel):
    """One 1-5 survey rating for one trial (trial numbers start at 1)."""

    trial: int
    question: Text
    value: int = Field(ge=1, le=5)


class SurveySubmission(BaseModel):
    """The whole post-completion survey: every question for every trial, and a comment."""

    ratings: list[Rating]
    comment: Text = Field(default="", max_length=5000)


def submit_survey(db: Session, participant: Participant, survey: SurveySubmission) -> None:
    """Store the survey (all or nothing) and finish the participant."""
    if participant.phase != Phase.SURVEY:
        raise Conflict(f"the survey is not open (now: {view_of(participant)})")
    codes = [q.code for q in guidance.get(participant.study.guidance).survey_questions()]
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
    participant.phase = Phase.DONE
    participant.finished_at = utcnow()
    db.flush()


def withdraw(db: Session, participant: Participant) -> None:
    """Stop a participant: unfinished trials are cancelled (their workers stop)."""
    if participant.phase == Phase.WITHDRAWN:
        raise Conflict("this participant has already been withdrawn")
    if participant.phase == Phase.DONE:  # their data is complete: keep it as given
        raise Conflict("this participant has finished the study and cannot be withdrawn")
    participant.phase = Phase.WITHDRAWN
    for trial in participant.trials:
        if trial.status not in FINISHED:
            trial.status = TrialStatus.CANCELLED
            trial.worker_token = None
    db.flush()

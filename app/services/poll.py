"""The participant page's state poll in two SQL Core statements (``flow.participant_state``'s twin).

Both read the rows their own way and hand them to :func:`app.services.page_state.build`,
the one builder of the page's state.

A page asks ``/p/<token>/api/state`` every 0.35 s; with 50 participants that is ~140 polls/s
on a 2-core machine. ``flow.participant_state`` answers it from ORM objects (participant,
lazy-loaded study and trials, three query statements), ~2 ms of Python per poll plus the
thread-pool hops of a sync route and its session dependency. ``read_state`` answers the same
dict from two pre-built Core statements on a plain connection:

1. the participant, its study and its trials (one row per trial, by position);
2. for the current trial: queries asked and answered, the latest clip's query, and the
   oldest unanswered query's row (LEFT JOIN), in one statement.

The writes a poll makes are the ORM path's: a paused trial is queued again (its participant
is back) and a query returned for the first time gets ``shown_at``. ``read_state`` does not
write; it returns them as a ``Writes`` for ``apply_writes`` (the route runs that in a thread,
since a write may wait on SQLite's lock, and before it answers). The state it returns already
shows their effect, as the ORM path's does. ``tests/app/test_app_poll.py`` checks both paths
give the same dict in every phase.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from sqlalchemy import and_, bindparam, func, or_, select, update
from sqlalchemy.engine import Connection
from sqlalchemy.orm import Session

from app.core.errors import Conflict, NotFound
from app.models import Condition, Participant, Query, Response, Study, Trial, utcnow
from app.services import page_state
from app.services.page_state import FINISHED, OPEN
from app.status import Phase, TrialStatus

_p, _s, _t = Participant.__table__, Study.__table__, Trial.__table__
_c = Condition.__table__
_q, _r = Query.__table__, Response.__table__

#: participant + study + its trials (ordered by position; one row with NULL trial if none)
_PARTICIPANT = (
    select(
        _p.c.id,
        _p.c.phase,
        _p.c.current_position,
        _s.c.guidance,
        _s.c.task,
        _t.c.id.label("trial_id"),
        _t.c.position,
        _t.c.status,
        _t.c.steps_done,
        _c.c.budget,
    )
    .select_from(
        _p.join(_s, _s.c.id == _p.c.study_id)
        .outerjoin(_t, _t.c.participant_id == _p.c.id)
        .outerjoin(_c, _c.c.id == _t.c.condition_id)
    )
    .where(_p.c.token == bindparam("token"))
    .order_by(_t.c.position)
)


def _trial_statement():  # noqa: ANN202 (a Core select)
    """Counts, the latest clip's query id and the pending query's row for one trial."""
    q_pending, r_pending = _q.alias("qp"), _r.alias("rp")
    pending_id = (
        select(q_pending.c.id)
        .select_from(q_pending.outerjoin(r_pending, r_pending.c.query_id == q_pending.c.id))
        .where(q_pending.c.trial_id == bindparam("trial_id"), r_pending.c.id.is_(None))
        .order_by(q_pending.c.seq)
        .limit(1)
        .correlate(None)
        .scalar_subquery()
    )
    q_latest = _q.alias("ql")
    latest_id = (
        select(q_latest.c.id)
        .where(
            q_latest.c.trial_id == bindparam("trial_id"),
            q_latest.c.clip_path.is_not(None),
            or_(q_latest.c.catch.is_(None), q_latest.c.catch.is_(False)),  # the robot's own
        )
        .order_by(q_latest.c.seq.desc())
        .limit(1)
        .correlate(None)
        .scalar_subquery()
    )
    q_all, r_all = _q.alias("qa"), _r.alias("ra")
    agg = (
        select(
            func.count(q_all.c.id).label("asked"),
            func.count(r_all.c.id).label("answered"),
            latest_id.label("latest"),
            pending_id.label("pending"),
        )
        .select_from(q_all.outerjoin(r_all, r_all.c.query_id == q_all.c.id))
        .where(q_all.c.trial_id == bindparam("trial_id"))
        .subquery("agg")
    )
    pq = _q.alias("pq")
    return select(
        agg.c.asked,
        agg.c.answered,
        agg.c.latest,
        pq.c.id,
        pq.c.seq,
        pq.c.kind,
        pq.c.abstract_state,
        pq.c.info,
        pq.c.clip_path_b,
        pq.c.shown_at,
    ).select_from(agg.outerjoin(pq, pq.c.id == agg.c.pending))


_TRIAL = _trial_statement()
_REWARD = select(_t.c.theta, _t.c.feature_names).where(_t.c.id == bindparam("trial_id"))
_RESUME = (
    update(_t)
    .where(and_(_t.c.id == bindparam("trial_id"), _t.c.status == TrialStatus.PAUSED))
    .values(status=TrialStatus.QUEUED)
)
_SHOWN = (
    update(_q)
    .where(and_(_q.c.id == bindparam("query_id"), _q.c.shown_at.is_(None)))
    .values(shown_at=bindparam("now"))
)


_START = (
    update(_p)
    .where(and_(_p.c.token == bindparam("b_token"), _p.c.phase == Phase.INSTRUCTIONS))
    .values(phase=Phase.TRIAL, current_position=0, started_at=bindparam("b_now"))
    .returning(_p.c.id)
)
_FIRST = and_(_t.c.participant_id == bindparam("b_participant"), _t.c.position == 0)
#: flow.start's arrival: queued unless started ahead (``flow.prestart``), T starts now
_QUEUE_FIRST = (
    update(_t)
    .where(_FIRST, _t.c.status.in_([TrialStatus.PENDING, TrialStatus.PAUSED]))
    .values(status=TrialStatus.QUEUED)
)
_START_FIRST = (
    update(_t).where(_FIRST, _t.c.started_at.is_(None)).values(started_at=bindparam("b_now"))
)


@dataclass
class Writes:
    """What a poll changes: a paused trial to queue again, a query shown the first time."""

    resume_trial: int | None = None
    shown_query: int | None = None

    def __bool__(self) -> bool:
        return self.resume_trial is not None or self.shown_query is not None


def read_state(conn: Connection, token: str) -> tuple[dict[str, Any], int | None, Writes]:
    """(the page's state, the current trial's id, the writes to apply); NotFound if unknown."""
    rows = conn.execute(_PARTICIPANT, {"token": token}).all()
    if not rows:
        raise NotFound("unknown participant link; check the address you were given")
    head = rows[0]
    trial = rows[head.current_position] if head.phase == Phase.TRIAL else None
    phase = Phase.TRIAL_DONE if trial is not None and trial.status in FINISHED else head.phase
    facts = page_state.StateRows(
        token=token,
        phase=phase,
        guidance=head.guidance,
        task=head.task,
        n_trials=sum(1 for r in rows if r.trial_id is not None),
    )
    writes = Writes()
    if trial is None:
        return page_state.build(facts), None, writes
    status = trial.status
    if status == TrialStatus.PAUSED:  # the participant is back: resume the robot
        status = TrialStatus.QUEUED
        writes.resume_trial = trial.trial_id
    agg = conn.execute(_TRIAL, {"trial_id": trial.trial_id}).one()
    pending = None
    if agg.id is not None and status in OPEN:
        if agg.shown_at is None:
            writes.shown_query = agg.id
        pending = page_state.QueryRow(
            agg.id, agg.seq, agg.kind, agg.abstract_state, agg.info, bool(agg.clip_path_b)
        )
    reward = None
    if page_state.wants_reward(head.guidance, status):
        row = conn.execute(_REWARD, {"trial_id": trial.trial_id}).one()
        reward = (row.theta, row.feature_names)
    facts = replace(
        facts,
        trial=page_state.TrialRow(trial.position, status, trial.steps_done, trial.budget),
        asked=agg.asked,
        answered=agg.answered,
        latest=agg.latest,
        pending=pending,
        reward=reward,
    )
    return page_state.build(facts), trial.trial_id, writes


def apply_writes(conn: Connection, writes: Writes) -> None:
    """Apply a poll's writes in ``conn``'s transaction (the caller commits; each is
    conditional, so a repeat changes nothing)."""
    if writes.resume_trial is not None:
        conn.execute(_RESUME, {"trial_id": writes.resume_trial})
    if writes.shown_query is not None:
        conn.execute(_SHOWN, {"query_id": writes.shown_query, "now": utcnow()})


def state_after_change(db: Session, token: str) -> dict[str, Any]:
    """The state after an action's commit, read (and its writes made) in ``db``'s connection.

    What ``flow.participant_state`` would answer there, for the fraction of its cost; the
    writes it reports are made and committed in ``db``'s transaction.
    """
    conn = db.connection()
    state, _, writes = read_state(conn, token)
    if writes:
        apply_writes(conn, writes)
        db.commit()
    return state


def start(conn: Connection, token: str) -> dict[str, Any]:
    """``flow.start`` in two conditional UPDATEs, then the state after it (``conn``'s transaction).

    Leaves the instructions (phase, position 0, ``started_at``) and queues the first trial;
    NotFound for an unknown token and Conflict when the participant is past the
    instructions, with ``flow.start``'s messages. Fifty participants pressing start in the
    same second made fifty ORM sessions (~5 ms of Python each, in turns on the GIL with the
    event loop); these statements take a fraction of that. The caller commits.
    """
    row = conn.execute(_START, {"b_token": token, "b_now": utcnow()}).first()
    if row is None:
        now, _, _ = read_state(conn, token)  # (NotFound for an unknown token)
        raise Conflict(f"the study has already started (now: {now['phase']})")
    conn.execute(_QUEUE_FIRST, {"b_participant": row.id})
    conn.execute(_START_FIRST, {"b_participant": row.id, "b_now": utcnow()})
    state, _, writes = read_state(conn, token)
    if writes:
        apply_writes(conn, writes)
    return state

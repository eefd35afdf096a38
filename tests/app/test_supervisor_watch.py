"""The supervisor's two watches over a live worker, decided by its tick on set-up states.

- The watchdog (``worker_stall_s``): a worker that does not wait on an answer and shows no
  progress since its start (no step or query: ``trial.heartbeat_at``; no answer taken) is
  killed and its trial restarted (the crash path: counted, then failed after
  ``worker_max_restarts``). A worker waiting on its participant's answer is not stalled,
  however long it waits, nor is a trial started ahead that waits at its first query for
  its participant to arrive, nor a worker process still on its way to its first write.
- Idle participants (``query_idle_s``): a query its participant, on the trial, leaves
  unanswered that long stops the worker and leaves the trial "idle", its slot free for
  another participant's queued trial; a trial started ahead is not counted idle.

Workers are stand-ins the test ends (``tests/app/fake_workers.py``); the passing of time
is set in the rows and in the workers' clocks, so nothing here waits.
"""

from __future__ import annotations

import time
from datetime import timedelta

import pytest
from sqlalchemy import select

from app.models import Query, Response, Trial, utcnow
from app.services import flow
from app.status import TrialStatus
from tests.app.fake_workers import start, two_participant_study

LONG_AGO = timedelta(seconds=600)


@pytest.fixture
def study(tmp_path):  # noqa: ANN201
    """(supervisor, sessions, [[trial ids of participant 1], [of participant 2]], spawned)."""
    supervisor, sessions, ids, spawned = two_participant_study(
        tmp_path,
        prestart_early="0",
        max_concurrent_learners=1,
        worker_stall_s=30,
        query_idle_s=90,
    )
    yield supervisor, sessions, ids, spawned
    supervisor.lock.release()


def _ask(sessions, trial_id: int, seq: int, when=None) -> int:  # noqa: ANN001
    """What the worker stores at a query (its heartbeat included); the query's id."""
    when = when or utcnow()
    with sessions() as db:
        query = Query(trial_id=trial_id, seq=seq, kind="evaluative", created_at=when)
        db.add(query)
        db.get(Trial, trial_id).heartbeat_at = when
        db.commit()
        return query.id


def _answer(sessions, query_id: int, when) -> None:  # noqa: ANN001
    with sessions() as db:
        db.add(Response(query_id=query_id, answer=1, key="U", answered_at=when))
        db.commit()


def _row(sessions, trial_id: int) -> tuple[str, int]:  # noqa: ANN001
    with sessions() as db:
        trial = db.get(Trial, trial_id)
        return trial.status, trial.restarts


def test_a_worker_without_progress_is_restarted(study) -> None:
    supervisor, sessions, ((first, _), _), spawned = study
    start(sessions, first)
    supervisor.tick()
    assert spawned == [first]
    query = _ask(sessions, first, 0, when=utcnow() - LONG_AGO)
    supervisor.tick()  # it waits on the person: not a stall, however long
    assert _row(sessions, first) == (TrialStatus.RUNNING, 0)
    _answer(sessions, query, when=utcnow())
    supervisor.tick()  # the answer is progress: it has worker_stall_s from there
    assert _row(sessions, first) == (TrialStatus.RUNNING, 0)
    assert not supervisor.handles[first].stopped
    with sessions() as db:  # ...and then nothing more
        db.scalar(select(Response)).answered_at = utcnow() - LONG_AGO
        db.commit()
    stalled = supervisor.handles[first]
    supervisor.tick()
    assert stalled.stopped, "the stalled worker is killed"
    assert spawned == [first, first], "and its trial started again"
    assert _row(sessions, first) == (TrialStatus.RUNNING, 1)


def test_a_stalled_worker_fails_after_its_restarts(study) -> None:
    supervisor, sessions, ((first, _), _), spawned = study
    start(sessions, first)
    supervisor.tick()
    for restarts in range(1, supervisor.settings.worker_max_restarts + 2):
        with sessions() as db:
            db.get(Trial, first).heartbeat_at = utcnow() - LONG_AGO
            db.commit()
            supervisor.tick()
        if restarts <= supervisor.settings.worker_max_restarts:
            assert _row(sessions, first) == (TrialStatus.RUNNING, restarts)
    assert _row(sessions, first) == (
        TrialStatus.FAILED,
        supervisor.settings.worker_max_restarts + 1,
    )
    assert first not in supervisor.workers


def test_a_recent_heartbeat_or_a_worker_not_started_is_not_a_stall(study) -> None:
    supervisor, sessions, ((first, _), _), spawned = study
    start(sessions, first)
    supervisor.tick()
    with sessions() as db:  # a fresh heartbeat
        db.get(Trial, first).heartbeat_at = utcnow() - timedelta(seconds=25)
        db.commit()
    supervisor.tick()
    with sessions() as db:  # a worker process still starting: its first write is to come
        trial = db.get(Trial, first)
        trial.heartbeat_at, trial.worker_node = utcnow() - LONG_AGO, None
        db.commit()
    supervisor.tick()
    assert spawned == [first] and _row(sessions, first) == (TrialStatus.RUNNING, 0)
    assert not supervisor.handles[first].stopped


def test_an_unanswered_query_frees_the_slot(study) -> None:
    supervisor, sessions, ((first, _), (other, _)), spawned = study
    start(sessions, first)
    supervisor.tick()
    query = _ask(sessions, first, 0)
    start(sessions, other)
    supervisor.tick()  # the person has the query now; the other trial waits for the slot
    assert spawned == [first] and _row(sessions, other)[0] == TrialStatus.QUEUED
    waiting = supervisor.workers[first].waiting
    assert waiting is not None and waiting[0] == query
    supervisor.workers[first].waiting = (query, time.monotonic() - 89)
    supervisor.tick()
    assert spawned == [first]
    supervisor.workers[first].waiting = (query, time.monotonic() - 91)
    supervisor.tick()
    assert supervisor.handles[first].stopped
    assert _row(sessions, first) == (TrialStatus.IDLE, 0)
    assert spawned == [first, other], "the freed slot goes to the queued trial"
    with sessions() as db:  # the participant's key queues it again, on the same query
        flow.resume(db, db.get(Trial, first).participant)
        db.commit()
        assert db.get(Trial, first).status == TrialStatus.QUEUED
        assert flow.pending_query(db, db.get(Trial, first)).id == query


def test_a_trial_started_ahead_waits_at_its_first_query(study) -> None:
    supervisor, sessions, ((first, second), _), spawned = study
    with sessions() as db:  # on the instructions page, the first trial started ahead
        flow.prestart(db, db.get(Trial, first))
        db.commit()
    supervisor.tick()
    assert spawned == [first]
    _ask(sessions, first, 0, when=utcnow() - LONG_AGO)
    supervisor.tick()
    assert supervisor.workers[first].waiting is None  # not counted: nobody is on it yet
    assert _row(sessions, first) == (TrialStatus.RUNNING, 0) and spawned == [first]


def test_a_key_pressed_as_the_trial_went_idle_still_answers(study) -> None:
    supervisor, sessions, ((first, _), _), spawned = study
    start(sessions, first)
    supervisor.tick()
    query = _ask(sessions, first, 0)
    supervisor.tick()
    supervisor.workers[first].waiting = (query, time.monotonic() - 91)
    supervisor.tick()
    assert _row(sessions, first)[0] == TrialStatus.IDLE
    with sessions() as db:  # the answer is taken, and the trial queued again with it
        flow.answer(db, db.get(Trial, first).participant, query, "U")
        db.commit()
        assert db.get(Trial, first).status == TrialStatus.QUEUED
    supervisor.tick()
    assert spawned == [first, first] and _row(sessions, first)[0] == TrialStatus.RUNNING

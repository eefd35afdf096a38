"""The robot arm's lease, decided by the supervisor's tick from controlled database states.

Two participants of a Reaching-Real study (two trials each) on the one arm. The
supervisor's tick runs in the test's thread on a real SQLite file, its workers replaced by
handles the test ends by hand, so each order of events that once gave the arm to the wrong
participant is made exactly, without timing:

- the queue read before the participant's Continue and the holder read after it (the
  participant between trials lost the arm to another participant's queued trial, who then
  held it while they waited);
- a worker whose "done" is committed between the tick's look at its trial and its look at
  the process (the finished trial was run again as if it had crashed);
- a participant's next trial, started ahead, against another participant's queued trial
  made earlier (lower ids), before and after the Continue.

Each decision about the arm is logged at INFO with the trial and the participant.
"""

from __future__ import annotations

import logging

import pytest

from app.models import Participant, Trial, utcnow
from app.services import flow
from app.status import Phase, TrialStatus
from tests.app.fake_workers import start, two_participant_study


@pytest.fixture
def arm(tmp_path):  # noqa: ANN201
    """(supervisor, sessions, [[trial ids of participant 1], [of participant 2]], spawned)."""
    supervisor, sessions, ids, spawned = two_participant_study(
        tmp_path, task="reaching-real", max_concurrent_learners=4
    )
    yield supervisor, sessions, ids, spawned
    supervisor.lock.release()


def _finish(sessions, trial_id: int) -> None:  # noqa: ANN001
    """What a worker commits at its trial's end (run_trial): done, the next one queued."""
    with sessions() as db:
        trial = db.get(Trial, trial_id)
        trial.status, trial.finished_at, trial.steps_done = TrialStatus.DONE, utcnow(), 8
        flow.prestart_next(db, trial)
        db.commit()


def _continue(sessions, trial_id: int) -> None:  # noqa: ANN001
    """The participant of the finished ``trial_id`` presses Continue."""
    with sessions() as db:
        flow.advance(db, db.get(Trial, trial_id).participant)
        db.commit()


def _status(sessions, trial_id: int) -> tuple[str, int]:  # noqa: ANN001
    with sessions() as db:
        trial = db.get(Trial, trial_id)
        return trial.status, trial.restarts


def _holds_the_arm(supervisor, sessions, spawned, holder: int, waiter: int) -> None:  # noqa: ANN001
    """Trial ``holder`` starts and runs on the arm; trial ``waiter``, started next, waits."""
    start(sessions, holder)
    supervisor.tick()
    start(sessions, waiter)
    supervisor.tick()
    assert spawned == [holder]
    assert _status(sessions, waiter)[0] == TrialStatus.QUEUED


def _first_trial_on_the_arm(supervisor, sessions, ids, spawned) -> None:  # noqa: ANN001
    """Participant 1's first trial runs on the arm; participant 2's first one waits."""
    (p1a, _), (p2a, _) = ids
    _holds_the_arm(supervisor, sessions, spawned, p1a, p2a)


def test_continue_between_the_queue_read_and_the_holder_read(arm, caplog) -> None:
    supervisor, sessions, ids, spawned = arm
    (p1a, p1b), (p2a, _) = ids
    caplog.set_level(logging.INFO, logger="dualguide.supervisor")
    _first_trial_on_the_arm(supervisor, sessions, ids, spawned)
    _finish(sessions, p1a)
    supervisor.handles[p1a].code = 0  # the worker has exited
    holder = supervisor.robot_holder

    def continue_first(db):  # noqa: ANN001, ANN202
        # the tick has read the queue (participant 1 still on the "trial done" screen,
        # their next trial started ahead: after participant 2's); Continue commits now
        _continue(sessions, p1a)
        return holder(db)

    supervisor.robot_holder = continue_first
    supervisor.tick()
    assert spawned == [p1a, p1b], "participant 1's next trial must get the arm"
    assert _status(sessions, p2a)[0] == TrialStatus.QUEUED
    supervisor.robot_holder = holder
    supervisor.tick()  # and nothing else joins it on the arm
    assert spawned == [p1a, p1b]
    with sessions() as db:
        p2 = db.get(Trial, p2a).participant_id
        p1 = db.get(Trial, p1a).participant_id
    said = [r.getMessage() for r in caplog.records if r.levelno == logging.INFO]
    assert f"robot arm: trial {p1a} (participant {p1}) starts on the arm" in said
    assert f"robot arm: trial {p1b} (participant {p1}) starts on the arm" in said
    assert f"robot arm: trial {p2a} (participant {p2}) waits: trial {p1a} is on the arm" in said
    assert any(
        m.startswith(f"robot arm: held by participant {p1} between trials: trial {p1a} done")
        for m in said
    ), said
    assert f"robot arm: trial {p2a} (participant {p2}) waits: participant {p1} holds the arm" in (
        said
    )


def test_done_committed_between_the_row_read_and_the_exit_look(arm) -> None:
    supervisor, sessions, ids, spawned = arm
    (p1a, p1b), (p2a, _) = ids
    _first_trial_on_the_arm(supervisor, sessions, ids, spawned)
    handle = supervisor.handles[p1a]

    def worker_ends() -> None:  # the worker commits its end and exits, just now
        _finish(sessions, p1a)
        handle.code = 0

    handle.on_exit_look = worker_ends
    supervisor.tick()
    assert _status(sessions, p1a) == (TrialStatus.DONE, 0), "a finished trial was re-run"
    assert spawned == [p1a, p1b]
    assert _status(sessions, p2a)[0] == TrialStatus.QUEUED


@pytest.mark.parametrize("pressed", [False, True], ids=["between", "after-continue"])
def test_next_trial_started_ahead_keeps_the_arm_from_earlier_ids(arm, pressed) -> None:
    supervisor, sessions, ids, spawned = arm
    # participant 2 (later ids) goes first; participant 1 (earlier ids) waits for the arm
    (p1a, _), (p2a, p2b) = ids
    _holds_the_arm(supervisor, sessions, spawned, p2a, p1a)
    _finish(sessions, p2a)
    supervisor.handles[p2a].code = 0
    if pressed:
        _continue(sessions, p2a)
    supervisor.tick()
    assert spawned == [p2a, p2b]
    assert _status(sessions, p1a)[0] == TrialStatus.QUEUED
    with sessions() as db:  # (the state was as meant)
        person = db.get(Participant, db.get(Trial, p2a).participant_id)
        assert person.phase == Phase.TRIAL and person.current_position == int(pressed)


def test_the_arm_passes_on_after_the_last_trial(arm) -> None:
    supervisor, sessions, ids, spawned = arm
    (p1a, p1b), (p2a, _) = ids
    _first_trial_on_the_arm(supervisor, sessions, ids, spawned)
    _finish(sessions, p1a)
    supervisor.handles[p1a].code = 0
    _continue(sessions, p1a)
    supervisor.tick()
    assert spawned == [p1a, p1b]
    _finish(sessions, p1b)
    supervisor.handles[p1b].code = 0
    supervisor.tick()
    assert spawned == [p1a, p1b, p2a]

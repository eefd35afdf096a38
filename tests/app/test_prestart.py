"""Trials started ahead: the robot's first query waits for the participant, T starts on arrival.

In-process app with its real supervisor and worker processes (TEST-ONLY scripted
learners, tests/app/scripted_learners.py). Opening the instructions starts the first
trial; a finished trial starts the next while its result is read; the trial's
``started_at`` (the trials export's T) is set when the participant arrives; a trial
started ahead gives its slot up to a trial a participant is on.
"""

from __future__ import annotations

import sqlite3
import time

from fastapi.testclient import TestClient

from tests.polling import supervisor_ticks, wait_until
from tests.studies import trial_row


def _trial(db: sqlite3.Connection, token: str, position: int) -> tuple:
    queries = "(select count(*) from query q where q.trial_id = t.id)"
    return trial_row(db, token, position, f"t.id, t.status, t.started_at, {queries}")


def _pending(client: TestClient, token: str) -> dict:
    return wait_until(lambda: client.get(f"/p/{token}/api/state").json()["query"])


def test_first_and_next_trials_start_ahead_and_time_from_arrival(tmp_path, app_study) -> None:  # noqa: ANN001
    with app_study(tmp_path, "ahead", 1) as (client, (token,), _web):
        db = sqlite3.connect(tmp_path / "dualguide.db", isolation_level=None)
        assert _trial(db, token, 0)[1] == "pending"
        assert client.get(f"/p/{token}").status_code == 200  # reads the instructions
        # the robot works and stops on its first query before the participant starts
        wait_until(lambda: _trial(db, token, 0)[3] >= 1)
        _, status, started_at, _ = _trial(db, token, 0)
        assert status == "running" and started_at is None
        time.sleep(0.3)
        before = time.time()
        assert client.post(f"/p/{token}/api/start").status_code == 200
        first = _pending(client, token)
        assert first["seq"] == 0
        started_at = _trial(db, token, 0)[2]
        assert started_at is not None
        from datetime import UTC, datetime

        stamp = datetime.fromisoformat(started_at)  # (SQLite keeps UTC without its offset)
        stamp = stamp if stamp.tzinfo else stamp.replace(tzinfo=UTC)
        assert stamp.timestamp() >= before - 0.05

        # answer trial 1 to its end; trial 2 is asked before "Continue"
        while client.get(f"/p/{token}/api/state").json()["phase"] == "trial":
            query = client.get(f"/p/{token}/api/state").json()["query"]
            if query:
                client.post(f"/p/{token}/api/answer", json={"query_id": query["id"], "key": "U"})
            time.sleep(0.02)
        assert client.get(f"/p/{token}/api/state").json()["phase"] == "trial_done"
        wait_until(lambda: _trial(db, token, 1)[3] >= 1)
        assert _trial(db, token, 1)[2] is None  # T has not started: they read the result
        assert _trial(db, token, 2)[1] == "pending"  # only the next one starts ahead
        assert client.post(f"/p/{token}/api/next").status_code == 200
        assert _trial(db, token, 1)[2] is not None
        nxt = client.get(f"/p/{token}/api/state").json()
        assert nxt["query"] is not None and nxt["trial"]["number"] == 2  # no wait at all


def test_a_trial_started_ahead_gives_its_slot_to_a_trial_someone_is_on(tmp_path, app_study) -> None:  # noqa: ANN001
    with app_study(tmp_path, "slots", 2, max_concurrent_learners=1) as (client, (a, b), _):
        db = sqlite3.connect(tmp_path / "dualguide.db", isolation_level=None)
        client.get(f"/p/{a}")  # A reads the instructions: A's first trial takes the slot
        wait_until(lambda: _trial(db, a, 0)[3] >= 1)
        ahead_query = db.execute(
            "select id from query where trial_id = ?", (_trial(db, a, 0)[0],)
        ).fetchone()[0]
        assert client.post(f"/p/{b}/api/start").status_code == 200  # B starts without reading
        query_b = _pending(client, b)
        assert query_b["seq"] == 0
        assert _trial(db, a, 0)[1] == "paused"
        # A arrives: A's trial resumes on the query it had stored
        assert client.post(f"/p/{a}/api/start").status_code == 200
        client.post(f"/p/{b}/api/answer", json={"query_id": query_b["id"], "key": "U"})
        assert _pending(client, a)["id"] == ahead_query


def test_prestart_early_starts_the_next_trial_on_arrival(tmp_path, app_study) -> None:  # noqa: ANN001
    with app_study(tmp_path, "early", 1, prestart_early=True, max_concurrent_learners=3) as (
        client,
        (token,),
        _,
    ):
        db = sqlite3.connect(tmp_path / "dualguide.db", isolation_level=None)
        assert client.post(f"/p/{token}/api/start").status_code == 200
        assert _trial(db, token, 1)[1] in ("queued", "running")
        wait_until(lambda: _trial(db, token, 1)[3] >= 1)  # trial 2 waits at its first query
        assert client.get(f"/p/{token}/api/state").json()["trial"]["number"] == 1
        assert _trial(db, token, 0)[1] == "running" and _trial(db, token, 1)[2] is None
        assert _trial(db, token, 2)[1] == "pending"


def test_prestart_early_auto_starts_the_next_trial_only_with_a_core_for_it(
    tmp_path, app_study, monkeypatch
) -> None:  # noqa: ANN001
    import app.workers.supervisor as supervision

    monkeypatch.setattr(supervision.os, "cpu_count", lambda: 2)
    with app_study(tmp_path, "auto", 2, prestart_early="auto", max_concurrent_learners=4) as (
        client,
        (a, b),
        web,
    ):
        db = sqlite3.connect(tmp_path / "dualguide.db", isolation_level=None)
        assert client.post(f"/p/{a}/api/start").status_code == 200
        # not on arrival: once A's first trial has its first query, A's second starts
        assert _pending(client, a)["seq"] == 0
        wait_until(lambda: _trial(db, a, 1)[1] in ("queued", "running"))
        wait_until(lambda: _trial(db, a, 1)[3] >= 1)  # and waits at its own first query
        assert _trial(db, a, 1)[2] is None  # T starts when A arrives
        # B arrives; once B's first trial waits on its first query, all three running
        # trials wait on answers and leave the cores: B's second trial starts ahead too
        assert client.post(f"/p/{b}/api/start").status_code == 200
        assert _pending(client, b)["seq"] == 0
        wait_until(lambda: _trial(db, b, 1)[1] in ("queued", "running"))
        supervisor_ticks(web.state.supervisor)  # its chances: only the trial after the current
        assert _trial(db, a, 2)[1] == "pending"


def test_computing_trials_counts_queued_and_running_without_a_waiting_query(
    tmp_path, app_study
) -> None:  # noqa: ANN001
    from app.models import Query, Response, Trial
    from app.workers.supervisor import computing_trials

    with app_study(tmp_path, "count", 3, prestart=False) as (_, _tokens, web):
        with web.state.sessions() as db:
            trials = db.query(Trial).order_by(Trial.id).all()  # 3 participants x 3 trials
            waiting, answered, fresh, queued, paused = trials[:5]
            for trial in (waiting, answered, fresh):
                trial.status = "running"
            queued.status, paused.status = "queued", "paused"
            db.add(Query(trial=waiting, seq=0, kind="evaluative"))  # waits on an answer
            asked = Query(trial=answered, seq=0, kind="evaluative")
            db.add_all([asked, Response(query=asked, answer=1, key="U")])  # answered: it works
            db.flush()  # counted inside this transaction: the supervisor never sees these rows
            # answered (running, its query answered), fresh (running, nothing asked yet)
            # and queued compute; waiting, paused and the 4 pending ones do not
            assert computing_trials(db) == 3
            db.add(Query(trial=answered, seq=1, kind="evaluative"))  # its next query waits
            db.flush()
            assert computing_trials(db) == 2
            # on Ray an actor holds its CPU while it waits: every running trial counts
            assert computing_trials(db, waiting_counts=True) == 4
            db.rollback()

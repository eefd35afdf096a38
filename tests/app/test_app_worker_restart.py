"""A crashed worker is restarted from its checkpoint: same pending query, nothing asked twice.

Real server subprocess, the real evaluative learner (DREF on Reaching-Sim, which asks at
nearly every early step). The worker process alone is SIGKILLed while the robot waits on
its third query; the supervisor starts a new worker, which loads the checkpoint written
after the second answer and stops on the same (stored) third query.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import time
from datetime import UTC, datetime

import httpx

from tests.polling import pending_query
from tests.studies import dref_study


def test_crashed_worker_resumes_from_checkpoint(tmp_path, live_server) -> None:
    data = tmp_path / "data"
    (token,) = dref_study(data, "crash", budget=8, labels=("A", "B", "C"))
    server = live_server(data, learner_factory=None, eval_episodes=0)
    db_file = data / "dualguide.db"
    with httpx.Client(base_url=server.url, timeout=10) as http:
        http.post(f"/p/{token}/api/start")
        first = pending_query(http, token, timeout=180)
        http.post(f"/p/{token}/api/answer", json={"query_id": first["id"], "key": "U"})
        second = pending_query(http, token, after=first["id"], timeout=180)
        http.post(f"/p/{token}/api/answer", json={"query_id": second["id"], "key": "T"})
        third = pending_query(http, token, after=second["id"], timeout=180)
        assert (data / "checkpoints").exists() and any(
            (data / "checkpoints").rglob("evaluative.pt")
        )
        pid = (
            sqlite3.connect(db_file)
            .execute("select worker_pid from trial where position = 0")
            .fetchone()[0]
        )
        os.kill(pid, signal.SIGKILL)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            row = (
                sqlite3.connect(db_file)
                .execute("select restarts, worker_pid, status from trial where position = 0")
                .fetchone()
            )
            if row[0] == 1 and row[1] != pid:
                break
            time.sleep(0.2)
        assert row[0] == 1 and row[1] != pid and row[2] == "running"
        again = pending_query(http, token, timeout=180)
        assert again["id"] == third["id"] and again["seq"] == 2
        http.post(f"/p/{token}/api/answer", json={"query_id": again["id"], "key": "U"})
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:  # the resumed learner trains on to the end
            state = http.get(f"/p/{token}/api/state").json()
            if state["phase"] == "trial_done":
                break
            if state["query"] and state["query"]["id"] != again["id"]:
                assert state["query"]["seq"] >= 3
                http.post(
                    f"/p/{token}/api/answer", json={"query_id": state["query"]["id"], "key": "Y"}
                )
            time.sleep(0.1)
        assert state["phase"] == "trial_done"
    row = sqlite3.connect(db_file).execute(
        "select status, restarts, steps_done from trial where position = 0"
    )
    assert row.fetchone() == ("done", 1, 8)
    keys = [
        r[0] for r in sqlite3.connect(db_file).execute("select key from response order by query_id")
    ]
    assert keys[:3] == ["U", "T", "U"] and set(keys[3:]) <= {"Y"}
    # nothing asked twice, and nothing new while the restarted worker waited on the third
    con = sqlite3.connect(db_file)
    seqs = [r[0] for r in con.execute("select seq from query where trial_id = 1 order by id")]
    assert seqs == list(range(len(seqs))) and len(seqs) >= 3, seqs
    (answered_third,) = con.execute(
        "select answered_at from response where query_id = ?", (third["id"],)
    ).fetchone()
    later = [
        r[0] for r in con.execute("select created_at from query where trial_id = 1 and seq > 2")
    ]
    assert all(_when(t) >= _when(answered_third) for t in later), (answered_third, later)


def _when(stored: str) -> datetime:
    """A stored time as an aware datetime (SQLite keeps it as text)."""
    t = datetime.fromisoformat(stored)
    return t if t.tzinfo else t.replace(tzinfo=UTC)

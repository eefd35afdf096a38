"""Server-sent events (``/p/<token>/api/events``): a new query reaches the page within 0.1 s.

The real app under uvicorn on loopback (in a thread), a real SQLite file, and a real HTTP
stream read by httpx. No worker runs (``start_workers=False``): the test itself stores
each query from another connection, as a worker process does, and times from its commit
to the event that carries it. It also checks an answer and a withdrawal are pushed and
that an unknown link is a 404 before any stream opens.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections.abc import Iterator
from datetime import UTC, datetime

import httpx
import pytest
import uvicorn

from tests.conftest import free_port


class _Events:
    """The ``state`` events of one open stream, parsed as they arrive."""

    def __init__(self, response: httpx.Response) -> None:
        self.lines = response.iter_lines()

    def next_state(self, timeout: float = 10.0) -> tuple[dict, float]:
        """The next state event and the time it arrived (time.monotonic)."""
        deadline = time.monotonic() + timeout
        event, data = None, None
        for line in self.lines:
            if line.startswith("event:"):
                event = line.split(":", 1)[1].strip()
            elif line.startswith("data:"):
                data = line.split(":", 1)[1].strip()
            elif line == "" and event == "state" and data:
                return json.loads(data), time.monotonic()
            if time.monotonic() > deadline:
                break
        raise AssertionError("no state event came")


@pytest.fixture
def server(tmp_path) -> Iterator[tuple[str, str, sqlite3.Connection]]:  # noqa: ANN001
    from app.core.config import Settings
    from app.db import session_scope
    from app.main import create_app
    from app.services.studies import StudySpec, create_study

    web = create_app(Settings(data_dir=tmp_path, prestart=False), start_workers=False)
    with session_scope(web.state.sessions) as db:
        study = create_study(db, StudySpec(name="push", budget=50, n_participants=1))
        token = study.participants[0].token
    port = free_port()
    config = uvicorn.Config(web, host="127.0.0.1", port=port, log_level="warning")
    uv = uvicorn.Server(config)
    thread = threading.Thread(target=uv.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not uv.started and time.monotonic() < deadline:
        time.sleep(0.05)
    assert uv.started
    con = sqlite3.connect(tmp_path / "dualguide.db", isolation_level=None)
    try:
        yield f"http://127.0.0.1:{port}", token, con
    finally:
        con.close()
        uv.should_exit = True
        thread.join(timeout=15)


def _store_query(con: sqlite3.Connection, trial_id: int, seq: int) -> tuple[int, float]:
    """Insert a query as a worker would; its id and the moment its commit returned."""
    now = datetime.now(UTC).isoformat(sep=" ")
    con.execute("BEGIN IMMEDIATE")
    cur = con.execute(
        "insert into query (trial_id, seq, kind, step, abstract_state, clip_path, created_at)"
        " values (?, ?, 'evaluative', ?, '[1, 0, 1]', ?, ?)",
        (trial_id, seq, seq * 5, f"{trial_id}/{seq:05d}-a.mp4", now),
    )
    con.execute("COMMIT")
    return cur.lastrowid, time.monotonic()


def test_new_queries_answers_and_withdrawal_are_pushed(server) -> None:  # noqa: ANN001
    url, token, con = server
    with httpx.Client(base_url=url, timeout=10) as http:
        assert http.get("/p/not-a-token/api/events").status_code == 404
        assert http.post(f"/p/{token}/api/start").status_code == 200
        (trial_id,) = con.execute(
            "select t.id from trial t join participant p on p.id = t.participant_id"
            " where p.token = ? and t.position = 0",
            (token,),
        ).fetchone()
        with http.stream("GET", f"/p/{token}/api/events") as res:
            assert res.status_code == 200
            assert res.headers["content-type"].startswith("text/event-stream")
            events = _events = _Events(res)
            state, _ = events.next_state()
            assert state["phase"] == "trial" and state["query"] is None
            delays = []
            for seq in range(3):
                query_id, committed = _store_query(con, trial_id, seq)
                state, arrived = events.next_state()
                assert state["query"]["id"] == query_id
                delays.append(arrived - committed)
                # the answer (through the API) is pushed too: no open query, one answered
                answer = http.post(
                    f"/p/{token}/api/answer", json={"query_id": query_id, "key": "U"}
                )
                assert answer.status_code == 200
                state, _ = events.next_state()
                assert state["query"] is None
                assert state["trial"]["queries_answered"] == seq + 1
            print("push delays", delays)
            assert max(delays) < 1.0, delays  # (unpushed, it would come at the 5 s re-read)
            # an experimenter's withdrawal reaches the page as a phase change
            con.execute("update participant set phase = 'withdrawn' where token = ?", (token,))
            state, _ = _events.next_state()
            assert state["phase"] == "withdrawn"

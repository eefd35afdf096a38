"""SIGKILL the server mid-trial: every committed answer survives and the participant resumes.

A real ``dualguide serve`` subprocess on loopback (SQLite file, worker processes). The
trial runs the TEST-ONLY scripted learner (the point is the server and its workers).
"""

from __future__ import annotations

import time

import httpx

from app.core.config import Settings
from app.db import make_engine, make_sessionmaker, upgrade_to_head
from app.services.studies import StudySpec, create_study
from tests import pg
from tests.polling import pending_query, wait_until
from tests.polling import pid_alive as _alive


def _one_participant_study(data, name: str) -> str:  # noqa: ANN001 (a Path)
    """A study of one participant (budget 200) in a fresh database for ``data``; its token."""
    settings = Settings(data_dir=data, database_url=pg.url_for(data)).resolved()
    upgrade_to_head(settings.database_url)
    with make_sessionmaker(make_engine(settings.database_url))() as db:
        study = create_study(db, StudySpec(name=name, budget=200, n_participants=1))
        token = study.participants[0].token
        db.commit()
    return token


def _answer(http: httpx.Client, token: str, query: dict, key: str) -> int:
    """Answer ``query`` with ``key`` as the participant; the answer's HTTP status."""
    return http.post(
        f"/p/{token}/api/answer", json={"query_id": query["id"], "key": key}
    ).status_code


def test_sigkill_mid_trial_keeps_answers_and_resumes_at_the_same_query(
    tmp_path, live_server
) -> None:
    data = tmp_path / "data"
    token = _one_participant_study(data, "kill")
    server = live_server(data)
    with httpx.Client(base_url=server.url, timeout=10) as http:
        http.post(f"/p/{token}/api/start")
        answered, last = [], None
        for key in ("U", "T", "Y"):
            query = pending_query(http, token, after=last)
            assert _answer(http, token, query, key) == 200
            answered.append((query["id"], key))
            last = query["id"]
        waiting = pending_query(http, token, after=last)  # the robot has stopped on its 4th query
    db_file = data / "dualguide.db"
    worker_pid = (
        pg.connect(db_file)
        .execute("select worker_pid from trial where status = 'running' and position = 0")
        .fetchone()[0]
    )

    server.kill()
    deadline = time.monotonic() + 10
    while _alive(worker_pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(worker_pid), "the worker outlived its server"
    con = pg.connect(db_file)
    stored = con.execute("select query_id, key from response order by query_id").fetchall()
    assert stored == answered
    con.close()

    server.start()
    with httpx.Client(base_url=server.url, timeout=10) as http:
        state = http.get(f"/p/{token}/api/state").json()
        assert state["phase"] == "trial" and state["trial"]["number"] == 1
        again = pending_query(http, token)
        assert again["id"] == waiting["id"] and again["seq"] == waiting["seq"] == 3
        assert http.get(again["clips"][0]).status_code == 200
        assert _answer(http, token, again, "U") == 200
        nxt = pending_query(http, token, after=again["id"])
        assert nxt["seq"] == 4  # it goes on; answered queries are not asked again
    con = pg.connect(db_file)
    # (the next trial may have started early and asked its own first query meanwhile)
    first = "select id from trial where position = 0"
    seqs = [
        r[0] for r in con.execute(f"select seq from query where trial_id in ({first}) order by seq")
    ]
    assert seqs == list(range(len(seqs)))  # no duplicates
    assert con.execute("select count(*) from response").fetchone()[0] == 4
    assert con.execute("select restarts from trial where position = 0").fetchone()[0] == 0


def test_robot_of_an_away_participant_pauses_and_resumes_on_return(tmp_path, live_server) -> None:
    data = tmp_path / "data"
    token = _one_participant_study(data, "away")
    server = live_server(data, idle_pause_s=2)
    db_file = data / "dualguide.db"
    with httpx.Client(base_url=server.url, timeout=10) as http:
        http.post(f"/p/{token}/api/start")
        waiting = pending_query(http, token)
        pid = (
            pg.connect(db_file)
            .execute("select worker_pid from trial where position = 0")
            .fetchone()[0]
        )
        deadline = time.monotonic() + 20  # the participant closes the tab
        status = None
        while time.monotonic() < deadline:
            status = (
                pg.connect(db_file)
                .execute("select status from trial where position = 0")
                .fetchone()[0]
            )
            if status == "paused":
                break
            time.sleep(0.2)
        assert status == "paused"
        wait_until(lambda: not _alive(pid), timeout=10)  # its slot is free
        again = pending_query(http, token)  # back: the robot resumes on the same query
        assert again["id"] == waiting["id"]
        assert _answer(http, token, again, "T") == 200
        nxt = pending_query(http, token, after=again["id"])
        assert nxt["seq"] == 1

"""Several web processes on one PostgreSQL: one supervises, any serves, a kill hands over.

Two real ``dualguide serve`` processes on loopback share one PostgreSQL database (a
throwaway cluster, tests/pg.py) and one data folder (they run on one machine here; the
clips are in that folder). The trials run the TEST-ONLY scripted learner.
"""

from __future__ import annotations

import time

import httpx

from app.db import make_engine, make_sessionmaker, upgrade_to_head
from app.services.studies import StudySpec, create_study
from tests import pg
from tests.polling import pending_query


def _supervisors(url: str) -> list[int]:
    """Server pids holding the supervision lock (from the lock connection's name)."""
    con = pg.connect_url(url)
    try:
        rows = con.execute(
            "select a.application_name from pg_locks l join pg_stat_activity a on a.pid = l.pid "
            "where l.locktype = 'advisory' and l.granted"
        ).fetchall()
    finally:
        con.close()
    return [int(name.rsplit(" ", 1)[1]) for (name,) in rows]


def _answer(http: httpx.Client, token: str, query: dict, key: str) -> None:
    res = http.post(f"/p/{token}/api/answer", json={"query_id": query["id"], "key": key})
    assert res.status_code == 200, res.text


def _shared_study(database: str, name: str) -> tuple[str, list[str]]:
    """A new database on the session's PostgreSQL cluster, at the schema's head, holding a
    study ``name`` of two participants: (its URL, the participants' link tokens)."""
    url = pg.session_cluster().create_database(database)
    upgrade_to_head(url)
    with make_sessionmaker(make_engine(url))() as db:
        study = create_study(db, StudySpec(name=name, budget=200, n_participants=2))
        tokens = [p.token for p in study.participants]
        db.commit()
    return url, tokens


def test_one_of_two_servers_supervises_and_a_kill_hands_over(tmp_path, live_server) -> None:
    url, tokens = _shared_study("several", "two servers")
    data = tmp_path / "data"
    first = live_server(data, database_url=url, idle_pause_s=3)
    second = live_server(data, database_url=url, idle_pause_s=3)
    assert _supervisors(url) == [first.process.pid]

    answered = []
    with (
        httpx.Client(base_url=first.url, timeout=10) as a,
        httpx.Client(base_url=second.url, timeout=10) as b,
    ):
        # participant 0 only ever talks to the standby, participant 1 to the supervisor
        b.post(f"/p/{tokens[0]}/api/start")
        a.post(f"/p/{tokens[1]}/api/start")
        last = None
        for key in ("U", "T"):
            query = pending_query(b, tokens[0], after=last)
            assert b.get(query["clips"][0]).status_code == 200
            _answer(b, tokens[0], query, key)
            answered.append((query["id"], key))
            last = query["id"]
        _answer(a, tokens[1], pending_query(a, tokens[1]), "Y")
        waiting = pending_query(b, tokens[0], after=last)
        # seen only through the standby for longer than idle_pause_s: not paused
        deadline = time.monotonic() + 4.5
        while time.monotonic() < deadline:
            assert b.get(f"/p/{tokens[0]}/api/state").status_code == 200
            time.sleep(0.3)
        statuses = _trial_statuses(url)
        assert statuses[(0, 0)] == "running", statuses

        first.kill()
        killed = time.monotonic()
        while _supervisors(url) != [second.process.pid]:
            assert time.monotonic() - killed < 10, "no server took over supervision"
            time.sleep(0.1)
        again = pending_query(b, tokens[0], timeout=30)
        handover_s = time.monotonic() - killed
        assert again["id"] == waiting["id"]  # resumed on the same query, nothing re-asked
        _answer(b, tokens[0], again, "U")
        answered.append((again["id"], "U"))
        assert pending_query(b, tokens[0], after=again["id"])["seq"] == 3
        assert handover_s < 15
        print(f"supervision handed over and trial resumed {handover_s:.2f} s after the kill")
    stored = pg.connect_url(url)
    try:
        rows = stored.execute(
            "select r.query_id, r.key from response r join query q on q.id = r.query_id "
            "join trial t on t.id = q.trial_id join participant p on p.id = t.participant_id "
            "where p.number = 0 order by r.query_id"
        ).fetchall()
    finally:
        stored.close()
    assert [tuple(r) for r in rows] == answered


def _trial_statuses(url: str) -> dict[tuple[int, int], str]:
    con = pg.connect_url(url)
    try:
        rows = con.execute(
            "select p.number, t.position, t.status from trial t "
            "join participant p on p.id = t.participant_id"
        ).fetchall()
    finally:
        con.close()
    return {(n, pos): status for n, pos, status in rows}

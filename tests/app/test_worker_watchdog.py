"""A worker that makes no progress is killed and its trial restarted from its checkpoint.

A real ``dualguide serve`` on loopback with ``worker_stall_s=20`` runs the hanging test
learner (``tests/app/hanging_learners.py``): after the participant's first answer its
worker waits forever, taking no step, asking nothing and writing no heartbeat. The
supervisor's watchdog kills it and starts a new worker (the crash path: one restart
counted), which goes on past the answered query (not asked again) to the trial's end.
(The stall time leaves room for a worker's start on a loaded machine, which is no
progress either; the watch's rules, waiting on an answer included, are tested on the
supervisor's tick in ``tests/app/test_supervisor_watch.py``.)
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import httpx

from tests.polling import pending_query, pid_alive, wait_until
from tests.studies import dref_study

HANGING = str(Path(__file__).with_name("hanging_learners.py"))


def _row(db_file: Path) -> tuple:
    con = sqlite3.connect(db_file, timeout=30)
    try:
        return con.execute(
            "select status, restarts, worker_pid from trial where position = 0"
        ).fetchone()
    finally:
        con.close()


def test_a_hung_worker_is_restarted_from_its_checkpoint(tmp_path, live_server) -> None:
    data = tmp_path / "data"
    (token,) = dref_study(data, "hang", budget=15)
    server = live_server(data, learner_factory=HANGING, worker_stall_s=20, worker_nice=0)
    db_file = data / "dualguide.db"
    marker = data / "checkpoints" / "1" / "hung"
    with httpx.Client(base_url=server.url, timeout=10) as http:
        http.post(f"/p/{token}/api/start")
        first = pending_query(http, token, timeout=60)
        first_pid = _row(db_file)[2]
        http.post(f"/p/{token}/api/answer", json={"query_id": first["id"], "key": "U"})
        wait_until(marker.exists, timeout=30)  # the worker hangs now
        status, restarts, pid = wait_until(
            lambda: (r := _row(db_file))[1] == 1 and r[2] not in (None, first_pid) and r,
            timeout=120,
        )
        assert status == "running"
        wait_until(lambda: not pid_alive(first_pid), timeout=30)  # the hung worker was killed
        answered = {first["id"]}
        while True:  # the new worker goes on to the end
            state = http.get(f"/p/{token}/api/state").json()
            if state["phase"] == "trial_done":
                break
            query = state["query"]
            if query is not None and query["id"] not in answered:
                http.post(f"/p/{token}/api/answer", json={"query_id": query["id"], "key": "T"})
                answered.add(query["id"])
            wait_until(lambda: True)
    assert _row(db_file)[:2] == ("done", 1)
    con = sqlite3.connect(db_file)
    seqs = [r[0] for r in con.execute("select seq from query where trial_id = 1 order by id")]
    assert seqs == [0, 1, 2], seqs  # the answered query was not asked again
    keys = [r[0] for r in con.execute("select key from response order by query_id")]
    assert keys == ["U", "T", "T"]
    log = (data.parent / f"{data.name}-server.log").read_text()
    assert "trial 1: worker made no progress for 20 s; restarting from its checkpoint" in log

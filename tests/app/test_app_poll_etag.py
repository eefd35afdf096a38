"""The state poll's ETag / 304, the Core start, niced workers and the timing log.

In-process app (``create_app``) on a real SQLite file with its real supervisor and worker
processes; the trials run the TEST-ONLY scripted learners (tests/app/scripted_learners.py),
which ask through the real web teacher.
"""

from __future__ import annotations

import os
import sqlite3

import pytest
from fastapi.testclient import TestClient

from app.core.config import Settings
from app.main import create_app
from tests.polling import wait_until

WORKER_NICE = 7  # above the default 5, so setting it never needs privileges


@pytest.fixture(scope="module")
def server(tmp_path_factory, app_study):  # noqa: ANN001, ANN201
    data = tmp_path_factory.mktemp("etag")
    settings = {"max_concurrent_learners": 2, "worker_nice": WORKER_NICE}
    with app_study(data, "etag", 2, **settings) as (client, tokens, web):
        yield {"client": client, "tokens": tokens, "web": web, "db": data / "dualguide.db"}


def test_unchanged_state_is_304_and_a_change_gives_200_with_a_new_etag(server) -> None:
    client, token = server["client"], server["tokens"][0]
    first = client.get(f"/p/{token}/api/state")
    assert first.status_code == 200 and first.json()["phase"] == "instructions"
    tag = first.headers["etag"]
    assert tag.startswith('"') and tag.endswith('"') and len(tag) == 34

    same = client.get(f"/p/{token}/api/state", headers={"If-None-Match": tag})
    assert same.status_code == 304 and same.content == b""
    assert same.headers["etag"] == tag
    for header in (f"W/{tag}", f'"other", {tag}', "*"):
        assert (
            client.get(f"/p/{token}/api/state", headers={"If-None-Match": header}).status_code
            == 304
        )
    stale = client.get(f"/p/{token}/api/state", headers={"If-None-Match": '"stale"'})
    assert stale.status_code == 200 and stale.headers["etag"] == tag

    started = client.post(f"/p/{token}/api/start")
    assert started.status_code == 200 and started.json()["phase"] == "trial"
    moved = client.get(f"/p/{token}/api/state", headers={"If-None-Match": tag})
    assert moved.status_code == 200 and moved.json()["phase"] == "trial"
    assert moved.headers["etag"] != tag

    # a 304 poll still counts as the participant being there (their robot is not paused)
    supervisor = server["web"].state.supervisor
    query = wait_until(lambda: client.get(f"/p/{token}/api/state").json()["query"])
    res = client.get(f"/p/{token}/api/state")
    trial_id = next(iter(supervisor.workers), None)
    assert res.json()["query"] == query and trial_id is not None
    before = supervisor.last_seen[trial_id]
    again = client.get(f"/p/{token}/api/state", headers={"If-None-Match": res.headers["etag"]})
    assert again.status_code == 304 and supervisor.last_seen[trial_id] > before
    con = sqlite3.connect(server["db"])
    try:
        shown = con.execute("select shown_at from query where id = ?", (query["id"],)).fetchone()
    finally:
        con.close()
    assert shown[0] is not None


def test_start_twice_is_a_conflict_and_an_unknown_token_is_404(server) -> None:
    client, token = server["client"], server["tokens"][1]
    assert client.post(f"/p/{token}/api/start").status_code == 200
    again = client.post(f"/p/{token}/api/start")
    assert again.status_code == 409
    assert again.json()["detail"] == "the study has already started (now: trial)"
    unknown = client.post("/p/no-such-token/api/start")
    assert unknown.status_code == 404 and "unknown participant link" in unknown.json()["detail"]
    con = sqlite3.connect(server["db"])
    try:
        row = con.execute(
            "select p.phase, p.current_position, p.started_at is not null, t.status "
            "from participant p join trial t on t.participant_id = p.id and t.position = 0 "
            "where p.token = ?",
            (token,),
        ).fetchone()
    finally:
        con.close()
    assert row[:3] == ("trial", 0, 1) and row[3] in ("queued", "running", "done")


def test_workers_run_at_the_configured_niceness(server) -> None:
    supervisor = server["web"].state.supervisor
    workers = wait_until(lambda: [w.process.pid for w in supervisor.workers.values()])
    expected = min(19, os.getpriority(os.PRIO_PROCESS, 0) + WORKER_NICE)
    assert supervisor.worker_priority == expected
    assert [os.getpriority(os.PRIO_PROCESS, pid) for pid in workers] == [expected] * len(workers)


def test_timing_log_records_requests(tmp_path, monkeypatch) -> None:
    log = tmp_path / "timing.log"
    monkeypatch.setenv("DUALGUIDE_TIMING_LOG", str(log))
    web = create_app(Settings(data_dir=tmp_path / "data"), start_workers=False)
    with TestClient(web) as client:
        assert client.get("/p/nobody/api/state").status_code == 404
    lines = [line.split() for line in log.read_text().splitlines() if line.startswith("req ")]
    assert lines and lines[-1][3:] == ["GET", "/p/nobody/api/state", "404"]
    assert float(lines[-1][2]) >= 0

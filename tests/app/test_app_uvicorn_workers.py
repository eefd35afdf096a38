"""``uvicorn --workers 2`` on one PostgreSQL: one worker supervises, both serve, a kill hands over.

A real uvicorn master with two worker processes (``app.main:create_app --factory``,
settings from ``DUALGUIDE_*``) on loopback, a throwaway PostgreSQL cluster (tests/pg.py);
the trials run the TEST-ONLY scripted learner. Each request may land on either worker
(uvicorn's workers share one listening socket).
"""

from __future__ import annotations

import os
import signal
import time

import httpx

from tests.app.test_app_several_servers import _answer, _shared_study, _supervisors
from tests.app.uvicorn_master import uvicorn_master
from tests.conftest import free_port, server_env
from tests.polling import pending_query


def test_two_uvicorn_workers_one_supervisor_and_a_kill_hands_over(tmp_path) -> None:
    url, tokens = _shared_study("uvicorn_workers", "uvicorn")
    data = tmp_path / "data"
    data.mkdir()
    port = free_port()
    env = server_env(database_url=url, data_dir=data, idle_pause_s=30)
    base = f"http://127.0.0.1:{port}"
    with uvicorn_master(tmp_path, port, env, "HeadCapProtocol") as master:
        deadline = time.monotonic() + 120
        while True:
            assert master.process.poll() is None, master.tail()
            assert time.monotonic() < deadline, master.tail()
            try:
                if httpx.get(f"{base}/admin/login", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        while len(master.workers()) < 2:
            assert time.monotonic() < deadline
            time.sleep(0.2)
        workers = set(master.workers())
        while not _supervisors(url):
            assert time.monotonic() < deadline, "nobody supervises"
            time.sleep(0.2)
        roles: set[str] = set()  # each worker says whether it got the lock: both have tried
        while not {"ready", "standby"} <= roles:
            assert time.monotonic() < deadline, f"workers' states seen: {roles}"
            roles.add(httpx.get(f"{base}/healthz", timeout=2).json()["workers"])
            time.sleep(0.05)
        supervisors = _supervisors(url)
        assert len(supervisors) == 1 and supervisors[0] in workers, (supervisors, workers)

        with httpx.Client(base_url=base, timeout=10) as http:
            for token in tokens:
                assert http.post(f"/p/{token}/api/start").status_code == 200
            last = {t: None for t in tokens}
            for _ in range(2):  # answers through whichever worker the socket hands them to
                for token in tokens:
                    query = pending_query(http, token, after=last[token])
                    assert http.get(query["clips"][0]).status_code == 200
                    _answer(http, token, query, "U")
                    last[token] = query["id"]
            waiting = pending_query(http, tokens[0], after=last[tokens[0]])

            os.kill(supervisors[0], signal.SIGKILL)  # the supervising worker crashes
            killed = time.monotonic()
            while not [p for p in _supervisors(url) if p != supervisors[0]]:
                assert time.monotonic() - killed < 20, "no worker took over supervision"
                time.sleep(0.1)
            handover_s = time.monotonic() - killed
            again = pending_query(http, tokens[0], timeout=60)
            assert again["id"] == waiting["id"]  # the trial resumed on the same query
            _answer(http, tokens[0], again, "T")
            assert pending_query(http, tokens[0], after=again["id"])["seq"] == 3
            print(f"uvicorn: supervision handed over {handover_s:.2f} s after the kill")
        assert len(_supervisors(url)) == 1

"""``/healthz``: the server is up, and its trial workers' state; 503 with ``?ready=1`` while
they start (a real server whose fork server imports and warms up the learner stack)."""

from __future__ import annotations

import time

import httpx
from fastapi.testclient import TestClient

from app.core.config import Settings
from app.main import create_app


def test_off_without_workers_and_503_while_starting(tmp_path):
    web = create_app(Settings(data_dir=tmp_path / "data"), start_workers=False)
    with TestClient(web) as client:
        res = client.get("/healthz")
        assert res.status_code == 200 and res.json() == {"status": "ok", "workers": "off"}
        assert res.headers["cache-control"] == "no-store"
        assert client.get("/healthz?ready=1").status_code == 200  # nothing to wait for
        # (the state a starting supervisor reports; the live server below goes through it)
        web.state.supervisor.workers_state = lambda: "starting"
        assert client.get("/healthz").status_code == 200
        waiting = client.get("/healthz", params={"ready": 1})
        assert waiting.status_code == 503 and waiting.json()["workers"] == "starting"


def test_a_real_server_becomes_ready(tmp_path, live_server):
    # real learners: the fork server imports torch, robosuite and the learners and warms up
    server = live_server(tmp_path / "data", learner_factory=None)
    seen: list[str] = []
    deadline = time.monotonic() + 180
    with httpx.Client(base_url=server.url, timeout=10) as http:
        while time.monotonic() < deadline:
            state = http.get("/healthz").json()["workers"]
            if not seen or seen[-1] != state:
                seen.append(state)
            ready = http.get("/healthz", params={"ready": 1}).status_code
            if state == "ready":
                assert ready == 200
                break
            assert state == "starting" and ready in (200, 503), (state, ready)
            time.sleep(0.05)
    assert seen[-1] == "ready", seen
    assert seen in (["ready"], ["starting", "ready"]), seen

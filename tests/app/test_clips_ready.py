"""A study's dashboard says how ready this machine is for its participants.

A preference study's: how many of its task's clips this machine has drawn.

The background drawing (``app.workers.prepare_clips``) keeps how far it got beside the
clip cache; the dashboard reads it: nothing drawn yet, part of them (with the percentage),
all of them. An evaluative study's dashboard says nothing about clips. A real app on a
fresh data folder and cache folder (workers off), a logged-in experimenter.

Any study's: for how many participants yet to start the first query is made ahead
(``app.workers.first_query``, tested end to end in ``tests/app/test_first_query.py``; here
the made query is written as that module leaves it).
"""

from __future__ import annotations

import re

from experimenter_login import app_with_experimenters, login
from fastapi.testclient import TestClient

from app.workers.prepare_clips import _write_status, read_status, status_path

TASK = "reaching-sim"


def _study(client: TestClient, guidance: str) -> int:
    body = {"name": f"a {guidance} study", "n_participants": 1, "guidance": guidance}
    body["task"] = TASK
    if guidance == "preference":
        body["conditions"] = [
            {"label": "A", "algo": "drpl", "budget": 4},
            {"label": "B", "algo": "drpl-ss", "budget": 4},
        ]
    res = client.post("/admin/api/studies", json=body)
    assert res.status_code == 200, res.text
    return res.json()["id"]


def _line(client: TestClient, study: int) -> str | None:
    page = client.get(f"/admin/studies/{study}").text
    found = re.search(r'<p class="muted small" id="clips-ready"[^>]*>(.*?)</p>', page, re.S)
    return " ".join(found.group(1).split()) if found else None


def test_the_dashboard_shows_how_ready_the_clips_are(tmp_path, monkeypatch) -> None:
    cache = tmp_path / "cache"
    monkeypatch.setenv("DUALGUIDE_CACHE", str(cache))
    monkeypatch.setenv("DUALGUIDE_CLIP_CACHE", "1")  # (the suite's servers run without)
    monkeypatch.setenv("DUALGUIDE_PREPARE_CLIPS", "1")
    web = app_with_experimenters(tmp_path / "data", {"ann": "password1"})
    with TestClient(web) as client:
        login(client, "ann", "password1")
        preference, evaluative = _study(client, "preference"), _study(client, "evaluative")
        task = TASK
        assert read_status(task, cache) is None
        assert "not drawn yet" in _line(client, preference)
        _write_status(status_path(task, cache), 250, 1000)
        assert read_status(task, cache)["percent"] == 25
        assert "250 of 1000 ready (25 %)" in _line(client, preference)
        _write_status(status_path(task, cache), 1000, 1000)
        assert "all 1000 ready" in _line(client, preference)
        assert _line(client, evaluative) is None
    # a server that keeps no clip cache says nothing about one
    monkeypatch.setenv("DUALGUIDE_CLIP_CACHE", "0")
    web = app_with_experimenters(tmp_path / "data2", {"ben": "password2"})
    with TestClient(web) as client:
        login(client, "ben", "password2")
        assert _line(client, _study(client, "preference")) is None


def _first_line(client: TestClient, study: int) -> str | None:
    page = client.get(f"/admin/studies/{study}").text
    found = re.search(r'<p class="muted small" id="first-ready"[^>]*>(.*?)</p>', page, re.S)
    return " ".join(found.group(1).split()) if found else None


def test_the_dashboard_shows_for_whom_the_first_query_is_made(tmp_path) -> None:
    from app.models import Participant, Trial
    from app.services import next_query

    web = app_with_experimenters(tmp_path / "data", {"cy": "password3"})
    settings = web.state.settings
    with TestClient(web) as client:
        login(client, "cy", "password3")
        body = {"name": "two", "n_participants": 2, "guidance": "evaluative", "task": TASK}
        study = client.post("/admin/api/studies", json=body).json()["id"]
        assert "made ahead for 0 of the 2 participants yet to start" in _first_line(client, study)
        with web.state.sessions() as db:
            firsts = [
                t.id
                for t in db.query(Trial).join(Participant).filter(Trial.position == 0)
                .order_by(Participant.number)
            ]  # fmt: skip

        def make(trial_id: int, stamp: dict) -> None:
            rel = next_query.clip_name(trial_id, 0, None)
            (settings.clips_dir / rel).parent.mkdir(parents=True, exist_ok=True)
            (settings.clips_dir / rel).write_bytes(b"a clip")
            row = {"kind": "evaluative", "step": 5, "clips": [rel], "fingerprint": stamp}
            next_query.write(settings.clips_dir, trial_id, 0, None, row)

        make(firsts[0], next_query.fingerprint(settings))
        make(firsts[1], {**next_query.fingerprint(settings), "clip_max_frames": 3})  # stale
        assert "made ahead for 1 of the 2" in _first_line(client, study)
        make(firsts[1], next_query.fingerprint(settings))
        assert "made ahead for all 2 participants yet to start" in _first_line(client, study)
        first = client.get(f"/admin/api/studies/{study}/progress").json()["participants"][0]
        started = client.post(f"/p/{first['link'].rsplit('/', 1)[1]}/api/start").json()
        assert started["query"]["seq"] == 0  # stored from the one made ahead
        assert "made ahead for the one participant yet to start" in _first_line(client, study)

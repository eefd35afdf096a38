"""A participant's first query made before the server runs the trial (``dualguide study prepare``).

The real CLI makes it with the real EF-50 % learner (Reaching-Sim, training from its first
step: ``bench/training_factory.py``) and the real clip renderer, with the next query of
each answer to it; then a real ``dualguide serve`` on loopback runs the trial and a
participant thread answers U, T and Y in turn through the participant API. Checked: the
Start's own reply shows the query made ahead (its clip, stored by the web process before
any worker ran), the first answer stores the prepared next query of that answer, the
worker that then runs the trial asks exactly those two first (it logs a stored query
that is not its own), and the whole trial's queries are the plain learner's for the same
seed and answers. A first query made under other settings is not used.
"""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import httpx

from app.services import next_query
from tests.app.look_ahead_run import answer_each_query, plain_queries, trial_record
from tests.bench_modules import bench_loopback

ROOT = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-c", "from app.cli import main; main()"]
TASK, ALGO, BUDGET = "reaching-sim", "ef-50", 12
ENV = {
    "DUALGUIDE_LEARNER_FACTORY": "bench/training_factory.py",
    "DUALGUIDE_BENCH_LEARNING_STARTS": "0",
    "DUALGUIDE_EVAL_EPISODES": "0",
    "DUALGUIDE_ANSWER_POLL_S": "0.05",
}


def _prepare(data: Path, env: dict[str, str]) -> str:
    done = subprocess.run(
        [*CLI, "study", "prepare", "--study", "1", "--data-dir", str(data)],
        cwd=ROOT, env={**os.environ, **env}, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def test_first_query_made_ahead_is_shown_at_start_and_is_the_learners(tmp_path: Path) -> None:
    lb = bench_loopback()
    data = tmp_path / "data"
    (token,) = lb.make_study(data, "first", task=TASK, budget=BUDGET, algos=[ALGO])
    out = _prepare(data, ENV)
    assert "first queries: 1 made" in out, out
    trial_id = 1
    clips = data / "clips"
    first = json.loads(next_query.record_path(clips, trial_id, 0, None).read_text())
    assert first["clips"] == [next_query.clip_name(trial_id, 0, None)]
    nexts = {a: next_query.read(clips, trial_id, 1, a) for a in (1, -1, 0)}
    assert all(nexts.values()), nexts  # each answer's next query, made with it
    assert "first queries: all made already" in _prepare(data, ENV)

    server = lb.LoopbackServer(data, learner_factory=ENV["DUALGUIDE_LEARNER_FACTORY"], env=ENV)
    replies: list[dict] = []
    _, errors = answer_each_query(
        server, token, lambda q: "uty"[q["seq"] % 3], on_start=replies.append
    )
    assert not errors, f"{errors}\n{server.tail()}"
    shown = replies[0]["query"]  # in Start's own reply: no worker was needed for it
    assert shown is not None and shown["seq"] == 0, replies
    log = server.tail()
    assert "is not the one the learner asks" not in log, log
    rows, n_queries, (seed, number, position, status, _) = trial_record(
        data / "dualguide.db", "q.seq, q.step, q.info, q.clip_path, q.clip_sha256, r.answer"
    )
    assert status == "done" and n_queries == len(rows) > 2
    assert rows[0][1:5] == (
        first["step"],
        json.dumps(first["info"]),
        first["clips"][0],
        first["sha256"][0],
    )
    made = nexts[rows[0][5]]
    assert rows[1][1:4] == (made["step"], json.dumps(made["info"]), made["clips"][0])
    seed = seed * 100_000 + number * 10 + position
    assert [(r[1], json.loads(r[2])) for r in rows] == plain_queries(
        TASK, ALGO, BUDGET, seed, [r[5] for r in rows]
    )
    assert list(next_query.folder(clips, trial_id).glob("*")) == []  # none left over


def test_first_query_made_under_other_settings_is_not_used(tmp_path: Path) -> None:
    lb = bench_loopback()
    data = tmp_path / "data"
    (token,) = lb.make_study(data, "other", task=TASK, budget=BUDGET, algos=[ALGO])
    _prepare(data, {**ENV, "DUALGUIDE_CLIP_MAX_FRAMES": "10"})  # the server shows 25
    assert next_query.record_path(data / "clips", 1, 0, None).exists()
    server = lb.LoopbackServer(data, learner_factory=ENV["DUALGUIDE_LEARNER_FACTORY"], env=ENV)
    server.start()
    try:
        with httpx.Client(base_url=server.url, timeout=30.0) as http:
            started = http.post(f"/p/{token}/api/start").json()
            assert started["query"] is None, started  # not stored: the worker makes its own
            assert not list(next_query.folder(data / "clips", 1).glob("*.json"))
            assert not (data / "clips" / next_query.clip_name(1, 0, None)).exists()
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                query = http.get(f"/p/{token}/api/state").json()["query"]
                if query is not None:
                    break
                time.sleep(0.1)
    finally:
        server.stop()
    with sqlite3.connect(data / "dualguide.db") as con:
        (clip,) = con.execute("select clip_path from query where seq = 0").fetchone()
    assert clip == "1/00000-a.mp4"  # the worker's own


def test_an_idle_server_makes_first_queries_in_the_background(tmp_path: Path) -> None:
    """The supervisor of a server that runs no trial makes the first queries of the
    participants yet to start (niceness 19; scripted learners: the making is the point)."""
    lb = bench_loopback()
    data = tmp_path / "data"
    tokens = lb.make_study(data, "background", budget=10, participants=2)
    server = lb.LoopbackServer(data, env={"DUALGUIDE_PREPARE_FIRST_QUERIES": "1"})
    server.start()
    try:
        with sqlite3.connect(data / "dualguide.db") as con:
            firsts = [r[0] for r in con.execute("select id from trial where position = 0")]
        assert len(firsts) == 2
        records = [next_query.record_path(data / "clips", t, 0, None) for t in firsts]
        log = data / "logs" / "first-queries.log"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # (its last line once it has made them all)
            if log.exists() and "first queries: {" in log.read_text():
                break
            time.sleep(0.2)
        assert "first queries: {'made': 2, 'skipped': 0, 'failed': 0}" in log.read_text()
        assert all(r.exists() for r in records), server.tail()
        with httpx.Client(base_url=server.url, timeout=30.0) as http:
            started = http.post(f"/p/{tokens[1]}/api/start").json()
            assert started["query"] is not None and started["query"]["seq"] == 0, started
            clip = http.get(f"/p/{tokens[1]}/clips/{started['query']['id']}/a.mp4")
            assert clip.status_code == 200 and clip.content[4:8] == b"ftyp"
    finally:
        server.stop()


def test_a_preference_trials_first_query_and_both_answers_next_made_ahead(tmp_path: Path) -> None:
    """The real DRPL learner (Lunar-Lander, a tiny pool): the first pair and each answer's
    next pair are made ahead, Start shows the first, the answer stores its next."""
    lb = bench_loopback()
    data = tmp_path / "data"
    (token,) = lb.make_study(
        data, "pairs", task="lunar-lander", guidance="preference", budget=3, algos=["drpl"]
    )
    env = {
        "DUALGUIDE_CACHE": str(tmp_path / "cache"),
        "DUALGUIDE_PREFERENCE_POOL_SIZE": "4",
        "DUALGUIDE_EVAL_EPISODES": "0",
        "DUALGUIDE_ANSWER_POLL_S": "0.05",
    }
    assert "first queries: 1 made" in _prepare(data, env)
    clips = data / "clips"
    first = next_query.read(clips, 1, 0, None)
    assert first is not None and len(first["clips"]) == 2 and len(first["sha256"]) == 2
    nexts = {a: next_query.read(clips, 1, 1, a) for a in (0, 1)}
    assert all(n is not None and len(n["clips"]) == 2 for n in nexts.values()), nexts
    replies: list[dict] = []
    server = lb.LoopbackServer(data, learner_factory="", env=env)
    _, errors = answer_each_query(
        server, token, lambda q: "1" if q["seq"] % 2 == 0 else "2", on_start=replies.append
    )
    assert not errors, f"{errors}\n{server.tail()}"
    assert replies[0]["query"] is not None and replies[0]["query"]["seq"] == 0, replies
    assert "is not the one the learner asks" not in server.tail()
    rows, _, (*_, status, _) = trial_record(
        data / "dualguide.db", "q.seq, q.info, q.clip_path, q.clip_path_b, r.answer"
    )
    assert status == "done" and len(rows) == 3
    assert [rows[0][2], rows[0][3]] == first["clips"]
    assert json.loads(rows[0][1]) == first["info"]
    assert [rows[1][2], rows[1][3]] == nexts[rows[0][4]]["clips"]

"""Evaluative look-ahead in a real worker: each answer's next steps and clip made before the key.

A real ``dualguide serve`` on loopback runs the real EF-50 % learner (Reaching-Sim,
training from its first step: ``bench/training_factory.py``) in its worker process with
the real clip renderer, every answer's branch prepared (``DUALGUIDE_LOOK_AHEAD=both``). A
participant thread answers U, T and Y in turn through the participant API, each once the
worker has drawn the next query's clip for all three answers. Checked: every later
query's clip was on disk before the answer that led to it was sent (made ahead, then
moved into place); the queries (steps and what the env reported at each) are those the
plain learner asks for the same seed and answers; the branches not chosen leave no file
and no query row behind, and the trial's step log has every step once.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from pathlib import Path

import httpx
import numpy as np

from app.core.config import Settings
from tests.app.test_preference_look_ahead import _ahead_files, _loopback

TASK, ALGO, BUDGET = "reaching-sim", "ef-50", 16
KEYS = {"u": 1, "t": -1, "y": 0}


def _wait_until_drawn(folder: Path, timeout: float = 60.0) -> int:
    """Until the look-ahead folder holds the three answers' clips (or fewer, stable 5 s:
    the trial's last steps have no next query)."""
    deadline = time.monotonic() + timeout
    last, since = -1, time.monotonic()
    while time.monotonic() < deadline:
        n = len(_ahead_files(folder))
        if n != last:
            last, since = n, time.monotonic()
        if n >= 3 or time.monotonic() - since > 5.0:
            return n
        time.sleep(0.05)
    return last


def test_evaluative_look_ahead_prepares_every_answer(tmp_path: Path) -> None:
    lb = _loopback()
    data = tmp_path / "data"
    (token,) = lb.make_study(data, "ahead", task=TASK, budget=BUDGET, algos=[ALGO])
    env = {
        "DUALGUIDE_ANSWER_POLL_S": "0.05",
        "DUALGUIDE_EVAL_EPISODES": "0",
        "DUALGUIDE_LOOK_AHEAD": "both",
        "DUALGUIDE_BENCH_LEARNING_STARTS": "0",
    }
    server = lb.LoopbackServer(data, learner_factory="bench/training_factory.py", env=env)
    sent: dict[int, float] = {}
    drawn: dict[int, int] = {}
    errors: list[str] = []

    def participant() -> None:
        api = f"/p/{token}/api"
        try:
            with httpx.Client(base_url=server.url, timeout=30.0) as http:
                http.post(f"{api}/start").raise_for_status()
                seen, keys = None, list(KEYS)
                deadline = time.monotonic() + 240
                while time.monotonic() < deadline:
                    state = http.get(f"{api}/state").json()
                    if state["phase"] != "trial":
                        return
                    q = state["query"]
                    if q is None or q["id"] == seen:
                        time.sleep(0.05)
                        continue
                    seen = q["id"]
                    folder = next((data / "clips").glob("*/ahead"))
                    drawn[q["seq"]] = _wait_until_drawn(folder)
                    sent[q["seq"]] = time.time()
                    key = keys[q["seq"] % len(keys)]
                    http.post(f"{api}/answer", json={"query_id": q["id"], "key": key})
                errors.append("timed out")
        except Exception as exc:  # noqa: BLE001 (reported by the assertion)
            errors.append(repr(exc))

    server.start()
    try:
        person = threading.Thread(target=participant)
        person.start()
        person.join(timeout=300)
    finally:
        server.stop()
    assert not errors, f"{errors}\n{server.tail()}"
    con = sqlite3.connect(data / "dualguide.db")
    try:
        rows = con.execute(
            "select q.seq, q.step, q.info, q.clip_path, r.answer, q.trial_id from query q "
            "join response r on r.query_id = q.id order by q.seq"
        ).fetchall()
        (n_queries,) = con.execute("select count(*) from query").fetchone()
        seed, number, position, status, trial_id = con.execute(
            "select s.seed, p.number, t.position, t.status, t.id from trial t "
            "join participant p on p.id = t.participant_id join study s on s.id = p.study_id"
        ).fetchone()
    finally:
        con.close()
    assert status == "done"
    assert len(rows) >= 4 and n_queries == len(rows)
    assert [r[0] for r in rows] == list(range(len(rows)))
    clips = data / "clips"
    # every later query's clip existed before the answer leading to it was sent
    assert all(drawn[seq] >= 1 for seq in range(len(rows) - 1)), drawn
    for seq, _, _, path, _, _ in rows[1:]:
        assert (clips / path).stat().st_mtime < sent[seq - 1], (seq, path)
    trial_dir = clips / str(rows[0][5])
    assert _ahead_files(trial_dir / "ahead") == []  # the branches not chosen: no file left
    assert set(trial_dir.glob("*.mp4")) == {clips / r[3] for r in rows}

    # the same queries as the plain learner with this seed and these answers
    from app.workers.web_teacher import _jsonable
    from learners.evaluative import PRESETS, build_learner

    answers = iter([r[4] for r in rows])

    class Replay:
        wants_snapshots = False

        def __init__(self) -> None:
            self.asked: list[tuple[int, dict]] = []

        def evaluate(self, query):  # noqa: ANN001, ANN202
            self.asked.append((int(query.step), _jsonable(query.info)))
            return next(answers)

    config = PRESETS[TASK].replace(
        total_steps=BUDGET, buffer_size=max(BUDGET + 100, 1000), learning_starts=0
    )
    replay = Replay()
    plain = build_learner(TASK, ALGO, replay, config, seed * 100_000 + number * 10 + position)
    plain.learn(BUDGET)
    assert [(r[1], json.loads(r[2])) for r in rows] == replay.asked

    # the step log: every step once, in order, the answers given at the queried ones
    from app.contracts.transitions import FOLDER, RECORDS, read_layout

    log = Settings(data_dir=data).resolved().checkpoints_dir / str(trial_id) / FOLDER
    records = np.fromfile(log / RECORDS, dtype=read_layout(log))
    assert records["step"].tolist() == list(range(1, BUDGET + 1))
    queried = records[records["queried"].astype(bool)]
    assert queried["step"].tolist() == [r[1] for r in rows]
    assert queried["answer"].tolist() == [r[4] for r in rows]

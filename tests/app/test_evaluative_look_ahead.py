"""Evaluative look-ahead in a real worker: each answer's next steps and clip made before the key.

A real ``dualguide serve`` on loopback runs the real EF-50 % learner (Reaching-Sim,
training from its first step: ``bench/training_factory.py``) in its worker process with
the real clip renderer, every answer's branch prepared (``DUALGUIDE_LOOK_AHEAD=both``). A
participant thread answers U, T and Y in turn through the participant API, each once the
worker has drawn the next query's clip for all three answers. Once, with those clips
ready, the worker is SIGKILLed: the restarted worker (from its checkpoint) asks the same
query again and prepares again. Checked: every later query's clip was on disk before the
answer that led to it was sent (made ahead, then moved into place); the queries (steps
and what the env reported at each) are those the plain learner asks for the same seed
and answers, the kill included; the branches not chosen leave no file and no query row
behind, and the trial's step log has every step, in order, with the answers given.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from app.core.config import Settings
from app.services.next_query import _tag
from tests.app.look_ahead_run import (
    WorkerPauses,
    ahead_files,
    answer_each_query,
    kill_worker,
    plain_queries,
    trial_record,
    wait_for_clips,
)
from tests.bench_modules import bench_loopback

TASK, ALGO, BUDGET, KILL_AT = "reaching-sim", "ef-50", 16, 3
KEYS = {"u": 1, "t": -1, "y": 0}


def _wait_until_drawn(folder: Path, seq: int, after: float = 0.0) -> int:
    """Until the worker has left the next query of all three answers to query ``seq`` on
    disk (``app.services.next_query``) made after ``after``, or at least one and no more
    for 6 s (a spare learner is built once per wait, so the first queries have fewer
    branches; the trial's last steps have no next query): how many."""
    return wait_for_clips(
        folder,
        lambda n, still_s: n >= 3 or (n >= 1 and still_s > 6.0),
        after,
        timeout=90.0,
        pattern=f"{seq + 1:05d}-*.json",
    )


def test_evaluative_look_ahead_prepares_every_answer(tmp_path: Path) -> None:
    lb = bench_loopback()
    data = tmp_path / "data"
    (token,) = lb.make_study(data, "ahead", task=TASK, budget=BUDGET, algos=[ALGO])
    env = {
        "DUALGUIDE_ANSWER_POLL_S": "0.05",
        "DUALGUIDE_EVAL_EPISODES": "0",
        "DUALGUIDE_LOOK_AHEAD": "both",
        "DUALGUIDE_BENCH_LEARNING_STARTS": "0",
    }
    server = lb.LoopbackServer(data, learner_factory="bench/training_factory.py", env=env)
    drawn: dict[int, int] = {}
    killed: list[tuple[int, int]] = []
    pauses = WorkerPauses(data / "dualguide.db")
    keys = list(KEYS)

    def choose(q: dict) -> str:
        folder = next((data / "clips").glob("*/ahead")).parent / "next"
        drawn[q["seq"]] = _wait_until_drawn(folder, q["seq"])
        if q["seq"] == KILL_AT and not killed:
            killed.append(kill_worker(data / "dualguide.db"))
            drawn[q["seq"]] = _wait_until_drawn(folder, q["seq"], after=time.time() - 0.5)
        if drawn[q["seq"]] >= 3:  # the web process alone may store the next query
            pauses.pause()
        return keys[q["seq"] % len(keys)]

    sent, errors = answer_each_query(server, token, choose, after_answer=pauses.resume)
    assert not errors, f"{errors}\n{server.tail()}"
    assert not pauses.expired, (
        pauses.expired
    )  # (then the worker could have stored the next query first)
    rows, n_queries, (seed, number, position, status, trial_id) = trial_record(
        data / "dualguide.db", "q.seq, q.step, q.info, q.clip_path, r.answer, q.trial_id"
    )
    assert status == "done"
    assert len(killed) == 1 and killed[0][0] != killed[0][1], killed  # a new worker took over
    assert len(rows) > KILL_AT + 1 and n_queries == len(rows)
    assert [r[0] for r in rows] == list(range(len(rows)))
    clips = data / "clips"
    # every query but the last had a branch drawn ahead; where all three answers' were,
    # the next query's clip existed before the answer leading to it was sent
    assert all(drawn[seq] >= 1 for seq in range(len(rows) - 1)), drawn
    ahead = [seq for seq in range(1, len(rows)) if drawn[seq - 1] >= 3]
    assert len(ahead) >= len(rows) // 2, drawn
    for seq in ahead:
        path = rows[seq][3]
        assert (clips / path).stat().st_mtime < sent[seq - 1], (seq, path)
    trial_dir = clips / str(rows[0][5])
    assert ahead_files(trial_dir / "ahead") == []  # the branches not chosen: no file left
    assert set(trial_dir.glob("*.mp4")) == {clips / r[3] for r in rows}, server.tail()
    # where every answer's branch was ready, the web process stored the next query at the
    # answer (the candidate's clip, app.services.next_query); no candidate is left over.
    # (The worker was stopped over those answers: it goes on the moment an answer is
    # committed and may store the query first, a race the row's unique (trial, seq) settles.)
    promoted = [
        seq
        for seq in range(1, len(rows))
        if rows[seq][3] == f"{rows[0][5]}/{seq:05d}-{_tag(rows[seq - 1][4])}-a.mp4"
    ]
    assert set(ahead) <= set(promoted), (promoted, ahead, [r[3] for r in rows])
    assert list((trial_dir / "next").glob("*")) == []

    # the same queries as the plain learner with this seed and these answers
    seed = seed * 100_000 + number * 10 + position
    asked = plain_queries(TASK, ALGO, BUDGET, seed, [r[4] for r in rows])
    assert [(r[1], json.loads(r[2])) for r in rows] == asked

    # the step log: every step (a step run again after the kill keeps its last record),
    # in order, the answers given at the queried ones
    from app.contracts.transitions import FOLDER, read_steps

    log = Settings(data_dir=data).resolved().checkpoints_dir / str(trial_id) / FOLDER
    records = read_steps(log)
    assert records["step"].tolist() == list(range(1, BUDGET + 1))
    queried = records["queried"].astype(bool)
    assert records["step"][queried].tolist() == [r[1] for r in rows]
    assert records["answer"][queried].tolist() == [r[4] for r in rows]

"""A trial's worker process SIGKILLed mid-training resumes from its checkpoint.

A real ``dualguide serve`` on loopback runs a real evaluative learner (SAC + human critic,
EF-50%, Lunar-Lander, a tiny budget) in its worker process; a participant thread answers
every query through the participant API. The worker is killed twice with SIGKILL: once
while the robot waits for the person (the query on screen must come back, the same
one) and once while the robot is moving and training (no answered query may be asked
again). The supervisor restarts the worker; it loads the checkpoint written after the
last answer, so its step count does not fall back towards zero, and the trial finishes
with every answer present exactly once.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import threading
import time
from pathlib import Path

import httpx

from tests.bench_modules import bench_loopback

ROOT = Path(__file__).resolve().parents[2]
BUDGET = 70


class Watcher(threading.Thread):
    """Polls the trial row at 50 Hz: (steps_done, worker_pid, restarts, status)."""

    def __init__(self, db_file: Path) -> None:
        super().__init__(daemon=True)
        self.db_file = db_file
        self.seen: list[tuple[float, int, int | None, int, str]] = []
        self.stop = threading.Event()

    def run(self) -> None:
        con = sqlite3.connect(self.db_file, timeout=30)
        try:
            while not self.stop.is_set():
                row = con.execute(
                    "select steps_done, worker_pid, restarts, status from trial where position = 0"
                ).fetchone()
                self.seen.append((time.monotonic(), *row))
                time.sleep(0.02)
        finally:
            con.close()

    def latest(self) -> tuple[int, int | None, int, str]:
        return self.seen[-1][1:] if self.seen else (0, None, 0, "")


class Person(threading.Thread):
    """Answers every query with U after a short look; records what was shown and answered."""

    def __init__(self, url: str, token: str) -> None:
        super().__init__(daemon=True)
        self.url, self.token = url, token
        self.shown: list[tuple[float, int]] = []  # each new query, when first seen
        self.seen: list[tuple[float, int]] = []  # every poll that showed a query
        self.answered: list[int] = []
        self.hold = threading.Event()  # set: look at the query but do not answer
        self.done = False
        self.errors: list[str] = []

    def run(self) -> None:
        api = f"/p/{self.token}/api"
        deadline = time.monotonic() + 240
        with httpx.Client(base_url=self.url, timeout=10.0) as http:
            http.post(f"{api}/start")
            while time.monotonic() < deadline:
                state = http.get(f"{api}/state").json()
                if state["phase"] == "trial_done":
                    self.done = True
                    return
                query = state.get("query")
                if query is None:
                    time.sleep(0.03)
                    continue
                now = time.monotonic()
                self.seen.append((now, query["id"]))
                if not self.shown or self.shown[-1][1] != query["id"]:
                    self.shown.append((now, query["id"]))
                if self.hold.is_set():
                    time.sleep(0.03)
                    continue
                time.sleep(0.05)
                res = http.post(f"{api}/answer", json={"query_id": query["id"], "key": "U"})
                if res.status_code == 200:
                    self.answered.append(query["id"])
                elif res.status_code != 409:
                    self.errors.append(f"{res.status_code} {res.text[:200]}")
        self.errors.append("the trial did not finish in time")


def _queries(db_file: Path) -> list[tuple[int, int, int, int]]:
    """(id, seq, step, answered?) of every query."""
    con = sqlite3.connect(db_file, timeout=30)
    try:
        return con.execute(
            "select q.id, q.seq, q.step, count(r.id) from query q "
            "left join response r on r.query_id = q.id group by q.id order by q.seq"
        ).fetchall()
    finally:
        con.close()


def _wait(cond, timeout: float, what: str) -> None:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def _kill_worker(watcher: Watcher, restarts: int, what: str) -> tuple[int, float]:
    """SIGKILL the trial's worker and wait for the next one, the ``restarts``-th restart:
    (the killed pid, the monotonic time of the kill)."""
    pid = watcher.latest()[1]
    os.kill(pid, signal.SIGKILL)
    killed = time.monotonic()
    _wait(
        lambda: watcher.latest()[1] not in (None, pid) and watcher.latest()[2] == restarts,
        60,
        what,
    )
    return pid, killed


def test_faults_worker_killed_resumes_from_checkpoint(tmp_path: Path) -> None:
    lb = bench_loopback()
    data = tmp_path / "data"
    (token,) = lb.make_study(
        data,
        "worker-kill",
        task="lunar-lander",
        guidance="evaluative",
        budget=BUDGET,
        participants=1,
        algos=["ef-50"],
    )
    db_file = data / "dualguide.db"
    server = lb.LoopbackServer(
        data,
        learner_factory="",
        env={"DUALGUIDE_EVAL_EPISODES": "0"},
    )
    server.start()
    watcher = Watcher(db_file)
    watcher.start()
    person = Person(server.url, token)
    person.start()
    try:
        checkpoint = data / "checkpoints"
        # 1) killed while a query waits for the person
        _wait(lambda: len(person.answered) >= 3, 180, "three answers")
        person.hold.set()
        _wait(lambda: any(a == 0 for *_, a in _queries(db_file)), 60, "a waiting query")
        waiting = next(q for q, _, _, a in _queries(db_file) if a == 0)
        _wait(lambda: person.shown and person.shown[-1][1] == waiting, 30, "the query shown")
        assert list(checkpoint.glob("*/evaluative.pt")), "no checkpoint after answers"
        pid1, killed_1 = _kill_worker(watcher, 1, "the worker restarted")
        restarted_1 = next(t for t, _, pid, *_ in watcher.seen if t > killed_1 and pid != pid1)
        _wait(lambda: any(t > restarted_1 for t, _ in person.seen), 60, "a query after restart")
        first_after = next(q for t, q in person.seen if t > restarted_1)
        assert first_after == waiting, "the query on screen came back unchanged"
        # 2) killed while the robot moves and trains between queries
        person.hold.clear()
        _wait(lambda: len(person.answered) >= 8, 180, "eight answers")
        _wait(lambda: all(a == 1 for *_, a in _queries(db_file)), 30, "robot working")
        queries = _queries(db_file)
        answered_before = {q for q, *_ in queries}
        floor = queries[-2][2] if len(queries) >= 2 else 0  # step of the next-to-last answer
        pid2, killed_2 = _kill_worker(watcher, 2, "the worker restarted again")
        person.join(timeout=240)
        assert person.done and not person.errors, person.errors
        # the person saw "trial_done" from the server; the watcher polls on its own clock,
        # so let it catch up with that commit before it stops
        _wait(lambda: watcher.latest()[3] == "done", 10, "the watcher to see the trial done")
    finally:
        watcher.stop.set()
        watcher.join(timeout=5)
        server.stop()
    shown_after = [q for t, q in person.shown if t > killed_2]
    assert not set(shown_after) & answered_before, "an answered query was asked again"
    # resumed from the checkpoint: the step count never fell back towards 0
    steps_after = [s for t, s, pid, *_ in watcher.seen if t > killed_2 and pid != pid2]
    assert steps_after and min(steps_after) >= floor > 0, (floor, steps_after[:5])
    final = watcher.seen[-1]
    assert final[4] == "done" and final[3] == 2, final
    queries = _queries(db_file)
    assert [seq for _, seq, _, _ in queries] == list(range(len(queries)))
    assert all(a == 1 for *_, a in queries), "every query answered exactly once"
    assert sorted(person.answered) == [q for q, *_ in queries]
    assert len(queries) >= 10

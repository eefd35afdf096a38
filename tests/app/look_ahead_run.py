"""A participant thread against a real server with look-ahead, for the look-ahead tests.

    sent, errors = answer_each_query(server, token, choose)   # server started and stopped
    n = wait_for_clips(folder, lambda n, still_s: n >= 4 or (n >= 2 and still_s > 5.0))
    old_pid, new_pid = kill_worker(data / "dualguide.db")
    rows, n_queries, (seed, number, position, status, trial_id) = trial_record(db_file, "q.seq")
    asked = plain_queries(task, algo, budget, seed * 100_000 + number * 10 + position, answers)

``choose(query)`` is called once per new query (the participant API's ``state["query"]``)
and returns the key to answer it with; it may wait (for the look-ahead's clips) or kill
the worker first. ``sent`` maps each query's ``seq`` to the wall time just before its
answer was sent.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx


def ahead_files(folder: Path, after: float = 0.0, pattern: str = "*.mp4") -> list[Path]:
    """The finished files (clips) in a look-ahead folder made after ``after`` (wall time)."""
    out = []
    for path in folder.glob(pattern):
        try:
            if ".tmp" not in path.name and path.stat().st_mtime > after:
                out.append(path)
        except FileNotFoundError:  # moved into place or discarded meanwhile
            pass
    return sorted(out)


def wait_for_clips(
    folder: Path,
    enough: Callable[[int, float], bool],
    after: float = 0.0,
    timeout: float = 60.0,
    pattern: str = "*.mp4",
) -> int:
    """How many clips (files matching ``pattern``, made after ``after``) the look-ahead
    folder holds once ``enough(count, seconds the count has not changed)``; at the
    timeout, the last count."""
    deadline = time.monotonic() + timeout
    last, since = -1, time.monotonic()
    while time.monotonic() < deadline:
        n = len(ahead_files(folder, after, pattern))
        if n != last:
            last, since = n, time.monotonic()
        if enough(n, time.monotonic() - since):
            return n
        time.sleep(0.05)
    return last


def kill_worker(db_file: Path) -> tuple[int, int]:
    """SIGKILL the trial's worker; (old pid, new pid) once the supervisor restarted it."""
    con = sqlite3.connect(db_file, timeout=30)
    try:
        (pid,) = con.execute("select worker_pid from trial").fetchone()
        os.kill(pid, signal.SIGKILL)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            (now,) = con.execute("select worker_pid from trial").fetchone()
            if now is not None and now != pid:
                return pid, now
            time.sleep(0.05)
        return pid, pid
    finally:
        con.close()


class PausedWorker:
    """The trial's worker stopped (SIGSTOP) until :meth:`resume`, at the latest after
    ``limit_s`` (a worker stopped inside a write would hold the database's lock; under
    the 30 s of its busy timeout and of the tests' HTTP client).

    While a worker is stopped, the web process is the only one that can store the next
    query at an answer: the race between the two writers (settled by the unique
    (trial, seq) row, ``app.services.next_query``) is decided for the web process.
    """

    def __init__(self, db_file: Path, limit_s: float = 20.0) -> None:
        con = sqlite3.connect(db_file, timeout=30)
        try:
            (self.pid,) = con.execute("select worker_pid from trial").fetchone()
        finally:
            con.close()
        self.expired = False  # resumed by the time limit, not by resume()
        os.kill(self.pid, signal.SIGSTOP)
        self._timer = threading.Timer(limit_s, self._expire)
        self._timer.daemon = True
        self._timer.start()

    def _expire(self) -> None:
        self.expired = True
        self.resume()

    def resume(self) -> None:
        self._timer.cancel()
        try:
            os.kill(self.pid, signal.SIGCONT)
        except ProcessLookupError:
            pass


class WorkerPauses:
    """The trial's worker stopped over chosen answers: :meth:`pause` in ``choose``,
    :meth:`resume` as ``answer_each_query``'s ``after_answer``; ``expired``: the queries
    whose answer outlasted the stop (the worker could then have stored the next one)."""

    def __init__(self, db_file: Path) -> None:
        self.db_file = db_file
        self.expired: list[int] = []
        self._paused: list[PausedWorker] = []

    def pause(self) -> None:
        self._paused.append(PausedWorker(self.db_file))

    def resume(self, q: dict) -> None:
        while self._paused:
            worker = self._paused.pop()
            worker.resume()
            if worker.expired:
                self.expired.append(q["seq"])


def answer_each_query(
    server: Any,
    token: str,
    choose: Callable[[dict], str],
    on_start: Callable[[dict], None] | None = None,
    after_answer: Callable[[dict], None] | None = None,
) -> tuple[dict[int, float], list[str]]:
    """Start ``server`` (a bench ``LoopbackServer``), answer each query of the participant's trial with the key
    ``choose`` gives until the trial is over, stop the server: (sent, errors).
    ``on_start``: called with the Start's reply (the page state); ``after_answer``: with
    the query once its answer's request has returned."""
    sent: dict[int, float] = {}
    errors: list[str] = []

    def participant() -> None:
        api = f"/p/{token}/api"
        try:
            with httpx.Client(base_url=server.url, timeout=30.0) as http:
                started = http.post(f"{api}/start")
                started.raise_for_status()
                if on_start is not None:
                    on_start(started.json())
                seen = None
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
                    key = choose(q)
                    sent[q["seq"]] = time.time()
                    http.post(f"{api}/answer", json={"query_id": q["id"], "key": key})
                    if after_answer is not None:
                        after_answer(q)
                errors.append("timed out")
        except Exception as exc:  # noqa: BLE001 (reported by the caller's assertion)
            errors.append(repr(exc))

    server.start()
    try:
        person = threading.Thread(target=participant)
        person.start()
        person.join(timeout=300)
    finally:
        server.stop()
    return sent, errors


def trial_record(db_file: Path, query_columns: str) -> tuple[list[tuple], int, tuple]:
    """What the study's one trial left in the database: its answered queries'
    ``query_columns`` (SQL over the query ``q`` and its response ``r``) in seq order, the
    number of queries in all, and (study seed, participant number, trial position, trial
    status, trial id)."""
    con = sqlite3.connect(db_file)
    try:
        rows = con.execute(
            f"select {query_columns} from query q join response r on r.query_id = q.id"
            " order by q.seq"
        ).fetchall()
        (n_queries,) = con.execute("select count(*) from query").fetchone()
        trial = con.execute(
            "select s.seed, p.number, t.position, t.status, t.id from trial t "
            "join participant p on p.id = t.participant_id join study s on s.id = p.study_id"
        ).fetchone()
    finally:
        con.close()
    return rows, n_queries, trial


def plain_queries(
    task: str, algo: str, budget: int, seed: int, answers: list[int]
) -> list[tuple[int, dict]]:
    """The (step, info) of each query the plain evaluative learner asks, with ``seed``,
    training from its first step (``bench/training_factory.py`` with
    ``DUALGUIDE_BENCH_LEARNING_STARTS=0``), given ``answers`` in turn."""
    from app.workers.web_teacher import _jsonable
    from learners.evaluative import PRESETS, build_learner

    given = iter(answers)

    class Replay:
        wants_snapshots = False

        def __init__(self) -> None:
            self.asked: list[tuple[int, dict]] = []

        def evaluate(self, query: Any) -> int:
            self.asked.append((int(query.step), _jsonable(query.info)))
            return next(given)

    config = PRESETS[task].replace(
        total_steps=budget, buffer_size=max(budget + 100, 1000), learning_starts=0
    )
    replay = Replay()
    build_learner(task, algo, replay, config, seed).learn(budget)
    return replay.asked

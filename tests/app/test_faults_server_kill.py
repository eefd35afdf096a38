"""The study server SIGKILLed at random points of a study, 20 times in a row, loses nothing.

A real ``dualguide serve`` on loopback with a real SQLite file; three participants
(two evaluative, one preference) press keys through the participant API while the
server is killed with SIGKILL at a random moment, then started again on the same data
folder. After every kill: each answer the server acknowledged (HTTP 200) is in the
database with the key pressed; after every restart: each participant is on the same
page, and a participant who had a query waiting sees that same query again. At the end
every participant finishes the study (survey included) and the export has every answer.

The learners are the test-only scripted ones (``tests/app/scripted_learners.py``): the
point is the server, its workers and the database, not training; they still ask through
the real web teacher in real worker processes.
"""

from __future__ import annotations

import random
import sqlite3
import threading
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[2]


def _loopback():  # noqa: ANN202 (a module)
    import importlib.util
    import sys

    name = "bench_loopback"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "bench" / "loopback.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


KILLS = 20


class Participant(threading.Thread):
    """Presses keys like the page does; survives the server going away under it."""

    def __init__(self, url: str, token: str, seed: int, acked: dict, lock: threading.Lock):
        super().__init__(daemon=True)
        self.url, self.token = url, token
        self.rng = random.Random(seed)
        self.acked, self.lock = acked, lock
        self.stop = threading.Event()
        self.finished = False
        self.errors: list[str] = []

    def run(self) -> None:
        api = f"/p/{self.token}/api"
        with httpx.Client(base_url=self.url, timeout=5.0) as http:
            while not self.stop.is_set():
                try:
                    if self._step(http, api):
                        self.finished = True
                        return
                except (httpx.HTTPError, ValueError):
                    time.sleep(0.05)  # the server is down (killed): try again

    def _step(self, http: httpx.Client, api: str) -> bool:
        res = http.get(f"{api}/state")
        if res.status_code != 200:
            self.errors.append(f"state {res.status_code} {res.text[:200]}")
            time.sleep(0.1)
            return False
        state = res.json()
        phase = state["phase"]
        if phase == "instructions":
            http.post(f"{api}/start")
        elif phase == "trial":
            query = state["query"]
            if query is None:
                time.sleep(0.05)
                return False
            time.sleep(self.rng.uniform(0.0, 0.15))  # the person looks at the clip
            key = self.rng.choice(query["keys"])
            res = http.post(f"{api}/answer", json={"query_id": query["id"], "key": key})
            if res.status_code == 200:
                with self.lock:
                    self.acked[query["id"]] = key
            elif res.status_code not in (409,):
                self.errors.append(f"answer {res.status_code} {res.text[:200]}")
        elif phase == "trial_done":
            http.post(f"{api}/next")
        elif phase == "survey":
            ratings = [
                {"trial": t, "question": q, "value": self.rng.randint(1, 5)}
                for t in range(1, state["n_trials"] + 1)
                for q in ("E", "I", "C")
            ]
            http.post(f"{api}/survey", json={"ratings": ratings, "comment": "kill test"})
        elif phase == "done":
            return True
        else:
            self.errors.append(f"unexpected phase {phase}")
            time.sleep(0.1)
        return False


def _snapshot(db_file: Path, tokens: list[str]) -> dict[str, tuple[str, int | None]]:
    """Per token: (page the participant is on, id of the query waiting for them or None)."""
    con = sqlite3.connect(db_file)
    try:
        out = {}
        for token in tokens:
            pid, phase, pos = con.execute(
                "select id, phase, current_position from participant where token = ?", (token,)
            ).fetchone()
            pending = None
            if phase == "trial":
                trial_id, status = con.execute(
                    "select id, status from trial where participant_id = ? and position = ?",
                    (pid, pos),
                ).fetchone()
                if status in ("done", "failed"):
                    phase = "trial_done"
                else:
                    row = con.execute(
                        "select q.id from query q left join response r on r.query_id = q.id "
                        "where q.trial_id = ? and r.id is null order by q.seq limit 1",
                        (trial_id,),
                    ).fetchone()
                    pending = row[0] if row else None
            out[token] = (phase, pending)
        return out
    finally:
        con.close()


def _answers(db_file: Path) -> dict[int, str]:
    con = sqlite3.connect(db_file)
    try:
        return dict(con.execute("select query_id, key from response").fetchall())
    finally:
        con.close()


def _resumed(url: str, token: str, before: tuple[str, int | None], deadline: float) -> str:
    """Wait until the restarted server shows ``before`` again; '' when it does, else why not."""
    phase, pending = before
    seen = None
    while time.monotonic() < deadline:
        try:
            state = httpx.get(f"{url}/p/{token}/api/state", timeout=5.0).json()
        except (httpx.HTTPError, ValueError):
            time.sleep(0.05)
            continue
        seen = (state["phase"], state["query"]["id"] if state.get("query") else None)
        if state["phase"] != phase:
            return f"{token[:6]}: was on {phase}, now on {state['phase']}"
        if pending is None or seen[1] == pending:
            return ""
        if seen[1] is not None:
            return f"{token[:6]}: was asked query {pending}, now query {seen[1]}"
        time.sleep(0.05)  # the trial's worker is starting again
    return f"{token[:6]}: did not come back to {before} (last seen {seen})"


def test_faults_server_sigkilled_20_times_loses_no_answer(tmp_path: Path) -> None:
    lb = _loopback()
    data = tmp_path / "data"
    tokens = lb.make_study(data, "kill-eval", guidance="evaluative", budget=15, participants=2)
    tokens += lb.make_study(data, "kill-pref", guidance="preference", budget=3, participants=1)
    db_file = data / "dualguide.db"
    server = lb.LoopbackServer(
        data,
        env={"DUALGUIDE_MAX_CONCURRENT_LEARNERS": "3", "DUALGUIDE_ANSWER_POLL_S": "0.05"},
    )
    rng = random.Random(20261212)
    acked: dict[int, str] = {}
    lock = threading.Lock()
    kill_phases: list[str] = []
    began = time.monotonic()
    try:
        for kill in range(KILLS):
            took = server.start()
            print(f"start {kill + 1}: {took:.1f} s (at {time.monotonic() - began:.0f} s)")
            if kill:
                before = _snapshot(db_file, tokens)
                deadline = time.monotonic() + 60
                problems = [_resumed(server.url, t, before[t], deadline) for t in tokens]
                assert not any(problems), f"after kill {kill}: {problems}"
            people = [
                Participant(server.url, t, seed=kill * 10 + i, acked=acked, lock=lock)
                for i, t in enumerate(tokens)
            ]
            for p in people:
                p.start()
            time.sleep(rng.uniform(0.2, 1.5))
            server.kill()
            for p in people:
                p.stop.set()
            for p in people:
                p.join(timeout=10)
                assert not p.errors, p.errors
            kill_phases += [phase for phase, _ in _snapshot(db_file, tokens).values()]
            stored = _answers(db_file)
            with lock:
                lost = {q: k for q, k in acked.items() if stored.get(q) != k}
            assert not lost, f"kill {kill + 1}: acknowledged answers lost or changed: {lost}"
        # the crashes hit the study while it was running, not only before or after it
        assert "trial" in kill_phases or "trial_done" in kill_phases, kill_phases

        server.start()
        people = [
            Participant(server.url, t, seed=999 + i, acked=acked, lock=lock)
            for i, t in enumerate(tokens)
        ]
        for p in people:
            p.start()
        for p in people:
            p.join(timeout=120)
        assert all(p.finished for p in people), [(p.token[:6], p.errors) for p in people]
        for p in people:
            assert not p.errors, p.errors
    finally:
        server.kill()
    stored = _answers(db_file)
    assert all(stored.get(q) == k for q, k in acked.items())
    assert server.starts == KILLS + 1
    con = sqlite3.connect(db_file)
    try:
        phases = [r[0] for r in con.execute("select phase from participant").fetchall()]
        answered = con.execute("select count(*) from response").fetchone()[0]
        per_query = con.execute(
            "select max(n) from (select count(*) n from response group by query_id)"
        ).fetchone()[0]
        ratings = con.execute("select count(*) from survey_answer where value is not null")
        n_ratings = ratings.fetchone()[0]
    finally:
        con.close()
    assert phases == ["done"] * 3
    # 2 evaluative x 3 trials x 3 queries + 1 preference x 3 trials x 3 queries
    assert answered == 2 * 3 * 3 + 3 * 3
    assert per_query == 1
    assert n_ratings == 3 * 3 * 3
    print(f"{KILLS} kills in {time.monotonic() - began:.0f} s; phases at kill: {kill_phases}")

"""Preference look-ahead in a real worker: next clips made before the answer, same queries, no leftovers.

A real ``dualguide serve`` on loopback runs the real DRPL learner (Lunar-Lander, a tiny
pool, 4 queries) in its worker process with the real clip renderer; a participant
thread answers through the participant API after the worker has prepared the next
query for both answers. Checked: every later query's clips were on disk before the
answer that led to it was sent (made ahead, then moved into place); the query sequence
is the one the plain learner asks for the same seed and answers; the branch not chosen
leaves no file and no query row behind. Once, with the look-ahead's clips ready, the
worker is SIGKILLed: the restarted worker (from its checkpoint) asks the same query,
prepares again, and no committed answer is lost or asked again.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import threading
import time
from pathlib import Path

import httpx
import numpy as np

from app.core.config import Settings
from app.workers.look_ahead import look_ahead_for

ROOT = Path(__file__).resolve().parents[2]
TASK, BUDGET, POOL, KILL_AT = "lunar-lander", 4, 4, 2


def _loopback():  # noqa: ANN202 (a module)
    import sys
    from importlib import util

    name = "bench_loopback"
    if name not in sys.modules:
        spec = util.spec_from_file_location(name, ROOT / "bench" / "loopback.py")
        module = util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


def _ahead_files(folder: Path, after: float = 0.0) -> list[Path]:
    out = []
    for path in folder.glob("*.mp4"):
        try:
            if ".tmp" not in path.name and path.stat().st_mtime > after:
                out.append(path)
        except FileNotFoundError:  # moved into place or discarded meanwhile
            pass
    return sorted(out)


def _wait_until_prepared(folder: Path, after: float = 0.0, timeout: float = 60.0) -> int:
    """Until the look-ahead folder holds both branches' clips (made after ``after``).

    That is 4 clips, or fewer when the branches share a fragment: then >= 2, stable for
    5 s. (1 s was too short on a loaded machine: the second branch learns its answer on a
    copy before its first clip appears, and the answer sent may be that branch's.)
    """
    deadline = time.monotonic() + timeout
    last, since = -1, time.monotonic()
    while time.monotonic() < deadline:
        n = len(_ahead_files(folder, after))
        if n != last:
            last, since = n, time.monotonic()
        if n >= 4 or (n >= 2 and time.monotonic() - since > 5.0):
            return n
        time.sleep(0.05)
    return last


def test_preference_look_ahead_prepares_both_answers(tmp_path: Path) -> None:
    lb = _loopback()
    data, cache = tmp_path / "data", tmp_path / "cache"
    (token,) = lb.make_study(
        data, "look", task=TASK, guidance="preference", budget=BUDGET, algos=["drpl"]
    )
    env = {
        "DUALGUIDE_CACHE": str(cache),
        "DUALGUIDE_PREFERENCE_POOL_SIZE": str(POOL),
        "DUALGUIDE_ANSWER_POLL_S": "0.05",
        "DUALGUIDE_EVAL_EPISODES": "0",
    }
    server = lb.LoopbackServer(data, learner_factory="", env=env)  # the real learners
    sent: dict[int, float] = {}  # seq -> wall time just before its answer was sent
    prepared: dict[int, int] = {}
    errors: list[str] = []
    killed: list[tuple[int, int]] = []

    def participant() -> None:
        api = f"/p/{token}/api"
        try:
            with httpx.Client(base_url=server.url, timeout=30.0) as http:
                http.post(f"{api}/start").raise_for_status()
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
                    if q["seq"] < BUDGET - 1:
                        folder = next((data / "clips").glob("*/ahead"))
                        prepared[q["seq"]] = _wait_until_prepared(folder)
                    if q["seq"] == KILL_AT:
                        killed.append(_kill_worker(data / "dualguide.db"))
                        prepared[q["seq"]] = _wait_until_prepared(folder, after=time.time() - 0.5)
                    key = "1" if q["seq"] % 2 == 0 else "2"
                    sent[q["seq"]] = time.time()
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
            "select q.seq, q.info, q.clip_path, q.clip_path_b, r.answer, q.trial_id from query q "
            "join response r on r.query_id = q.id order by q.seq"
        ).fetchall()
        (n_queries,) = con.execute("select count(*) from query").fetchone()
        seed, number, position, status = con.execute(
            "select s.seed, p.number, t.position, t.status from trial t join participant p "
            "on p.id = t.participant_id join study s on s.id = p.study_id"
        ).fetchone()
    finally:
        con.close()
    assert status == "done"
    assert len(killed) == 1 and killed[0][0] != killed[0][1], killed  # a new worker took over
    assert n_queries == BUDGET and [r[0] for r in rows] == list(range(BUDGET))
    clips = data / "clips"
    # every later query's clips existed before the answer leading to it was sent
    assert all(n >= 2 for n in prepared.values()), prepared
    for seq, _, path_a, path_b, _, _ in rows[1:]:
        for rel in (path_a, path_b):
            assert (clips / rel).stat().st_mtime < sent[seq - 1], (seq, rel)
    # the other branch: no file left in the look-ahead folder, only registered clips
    trial_dir = clips / str(rows[0][5])
    assert _ahead_files(trial_dir / "ahead") == []
    registered = {clips / r[2] for r in rows} | {clips / r[3] for r in rows}
    assert set(trial_dir.glob("*.mp4")) == registered

    # the same queries as the plain learner with this seed and these answers
    import json

    from learners.preference import PreferenceLearner, load_or_collect_pool, preset

    config = preset(TASK).with_(queries=BUDGET, pool_size=POOL)
    pool = load_or_collect_pool(
        TASK,
        n=POOL,
        seed=config.pool_seed,
        cache_dir=cache / "preference_pools",
        horizon=config.pool_horizon,
        progress=False,
    )
    answers = iter([r[4] for r in rows])

    class Replay:
        def compare(self, a, b):  # noqa: ANN001, ANN202
            return next(answers)

    plain = PreferenceLearner(
        TASK, "drpl", Replay(), config, seed=seed * 100_000 + number * 10 + position, pool=pool
    )
    plain.run()
    asked = []
    for r in rows:
        info = json.loads(r[1])
        asked.append([[info[s]["trajectory"], info[s]["start"], info[s]["end"]] for s in "ab"])
    assert asked == [[a["a"], a["b"]] for a in plain.answers]
    assert np.isfinite(plain.estimate()).all()


def _kill_worker(db_file: Path) -> tuple[int, int]:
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


def test_look_ahead_switch_and_non_preference_learners(tmp_path: Path) -> None:
    class Learner:
        def pending_index(self):  # noqa: ANN202
            return None

        def first_preferred_probability(self):  # noqa: ANN202
            return None

        def look_ahead_pieces(self, answer):  # noqa: ANN001, ANN202
            return None
            yield

        def look_ahead_both_pieces(self, answered=None):  # noqa: ANN001, ANN202
            return {}
            yield

    class Trial:
        def look_ahead_learner(self):  # noqa: ANN202
            return Learner()

    class Teacher:
        renderer = None
        max_frames = 5

    spare = lambda: False  # noqa: E731
    assert look_ahead_for(Trial(), Teacher(), tmp_path / "a", spare)._has_spare_core() is False
    both = look_ahead_for(Trial(), Teacher(), tmp_path / "a", spare, mode="both")
    assert both._has_spare_core() is True
    assert look_ahead_for(object(), Teacher(), tmp_path / "b") is None  # offers neither
    assert look_ahead_for(Trial(), Teacher(), tmp_path / "c", mode="0") is None
    # the setting reaches the worker through Settings (DUALGUIDE_LOOK_AHEAD)
    assert Settings(data_dir=tmp_path, look_ahead="both").look_ahead == "both"

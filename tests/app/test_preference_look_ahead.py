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

import time
from pathlib import Path

import numpy as np

from app.core.config import Settings
from app.workers.look_ahead import look_ahead_for
from tests.app.look_ahead_run import (
    WorkerPauses,
    ahead_files,
    answer_each_query,
    kill_worker,
    trial_record,
    wait_for_clips,
)
from tests.bench_modules import bench_loopback

TASK, BUDGET, POOL, KILL_AT = "lunar-lander", 4, 4, 2


def _wait_until_prepared(folder: Path, after: float = 0.0) -> int:
    """Until the look-ahead folder holds both branches' clips (made after ``after``).

    That is 4 clips, or fewer when the branches share a fragment: then >= 2, stable for
    5 s. (1 s was too short on a loaded machine: the second branch learns its answer on a
    copy before its first clip appears, and the answer sent may be that branch's.)
    """
    return wait_for_clips(folder, lambda n, still_s: n >= 4 or (n >= 2 and still_s > 5.0), after)


def test_preference_look_ahead_prepares_both_answers(tmp_path: Path) -> None:
    lb = bench_loopback()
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
    prepared: dict[int, int] = {}
    killed: list[tuple[int, int]] = []

    left: list[int] = []  # queries whose candidate was on disk when the answer was sent
    pauses = WorkerPauses(data / "dualguide.db")

    def choose(q: dict) -> str:
        key = "1" if q["seq"] % 2 == 0 else "2"
        if q["seq"] < BUDGET - 1:
            folder = next((data / "clips").glob("*/ahead"))
            prepared[q["seq"]] = _wait_until_prepared(folder)
        if q["seq"] == KILL_AT:
            killed.append(kill_worker(data / "dualguide.db"))
            prepared[q["seq"]] = _wait_until_prepared(folder, after=time.time() - 0.5)
        if q["seq"] < BUDGET - 1:  # the next query of this answer, left on disk
            candidate = folder.parent / "next" / f"{q['seq'] + 1:05d}-{int(key) - 1}.json"
            deadline = time.monotonic() + 5
            while not candidate.exists() and time.monotonic() < deadline:
                time.sleep(0.05)
            if candidate.exists():
                left.append(q["seq"] + 1)
                # the web process alone may store it (the worker would race it otherwise)
                pauses.pause()
        return key

    # seq -> time its answer was sent
    sent, errors = answer_each_query(server, token, choose, after_answer=pauses.resume)
    assert not errors, f"{errors}\n{server.tail()}"
    assert not pauses.expired, (
        pauses.expired
    )  # (then the worker could have stored the next query first)
    rows, n_queries, (seed, number, position, status, _) = trial_record(
        data / "dualguide.db", "q.seq, q.info, q.clip_path, q.clip_path_b, r.answer, q.trial_id"
    )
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
    assert ahead_files(trial_dir / "ahead") == []
    registered = {clips / r[2] for r in rows} | {clips / r[3] for r in rows}
    assert set(trial_dir.glob("*.mp4")) == registered
    # the next query left on disk for the answer given was stored by the web process at
    # the answer, both its clips (app.services.next_query); no candidate is left over
    assert len(left) >= BUDGET - 2, left
    trial = rows[0][5]
    for seq in left:
        tag = rows[seq - 1][4]
        assert rows[seq][2:4] == (
            f"{trial}/{seq:05d}-{tag}-a.mp4",
            f"{trial}/{seq:05d}-{tag}-b.mp4",
        )
    assert list((trial_dir / "next").glob("*")) == []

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

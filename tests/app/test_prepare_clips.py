"""Prepared preference clips: every fragment a learner asks about is in the cache first.

Real Lunar-Lander pool (a tiny one, collected here), real renderer (gymnasium's, via
``SimClipRenderer``), real H.264 clips, real DRPL / DRPL-SS / full_trajectory learners
asking the synthetic oracle.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.workers.clip_cache import ClipCache, clip_cache_for
from app.workers.clips import write_clip
from app.workers.learners import SimClipRenderer, clip_cache_salt
from app.workers.prepare_clips import (
    _TrajectoryFrames,
    _write_status,
    clips_to_draw,
    draw_clips,
    prepare,
    prepare_tasks,
    read_status,
    status_path,
)
from learners.preference import TRUE_THETA, PreferenceLearner, PreferenceOracle, preset
from learners.preference.pool import config_pool
from tests.bench_modules import bench_loopback

TASK = "lunar-lander"
MAX_FRAMES = 8
ROOT = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-c", "from app.cli import main; main()"]


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    config = preset(TASK).with_(
        pool_size=3, pool_horizon=30, fragment_length=6, queries=6, queries_per_dimension=1,
        candidate_pairs=50, burnin=20, thin=2, num_samples=10, cache_dir=str(cache),
    )  # fmt: skip
    counts = prepare(TASK, max_frames=MAX_FRAMES, cache_dir=cache, config=config)
    return cache, config, counts


def test_every_candidate_is_drawn_once(setup):
    cache, config, counts = setup
    assert counts["clips"] > 0 and counts["drawn"] + counts["cached"] == counts["clips"]
    again = prepare(TASK, max_frames=MAX_FRAMES, cache_dir=cache, config=config)
    assert again == {"drawn": 0, "cached": counts["clips"], "clips": counts["clips"]}
    status = read_status(TASK, cache)  # what the study's dashboard shows
    assert (status["done"], status["total"], status["percent"]) == (counts["clips"],) * 2 + (100,)


@pytest.mark.parametrize("method", ["drpl", "drpl-ss", "full_trajectory", "random_fragment"])
def test_what_the_learner_asks_is_already_cached(setup, method):
    cache_dir, config, _ = setup
    pool = config_pool(TASK, config, progress=False)
    learner = PreferenceLearner(TASK, method, PreferenceOracle(TRUE_THETA[TASK]), config, seed=3)
    learner.run()
    cache = clip_cache_for(SimClipRenderer(TASK), cache_dir)
    asked = [rec[side] for rec in learner.answers for side in ("a", "b")]
    assert asked
    for traj, start, end in asked:
        moments = list(pool.trajectories[traj].snapshots[start:end])[-MAX_FRAMES:]
        assert cache.has(moments), (method, traj, start, end)


class CountingRenderer:
    """The real renderer, counting the moments it is asked to draw."""

    def __init__(self, renderer):
        self.renderer, self.fps, self.drawn = renderer, renderer.fps, 0

    def frames(self, moments):
        self.drawn += len(moments)
        return self.renderer.frames(moments)


def test_each_moment_is_drawn_once_into_the_same_clips(setup, tmp_path):
    cache_dir, config, _ = setup
    clips = clips_to_draw(TASK, None, MAX_FRAMES, cache_dir, config)
    renderer = SimClipRenderer(TASK)
    counting = CountingRenderer(renderer)
    fresh = ClipCache(tmp_path / "cache", renderer.clip_cache_salt)
    counts = draw_clips(counting, fresh, clips)
    assert counts["drawn"] + counts["cached"] == len(clips) == counts["clips"]
    moments = {(traj, start + i) for traj, start, ms in clips for i in range(len(ms))}
    shown = sum(len(ms) for _traj, _start, ms in clips)
    assert counting.drawn == len(moments) < shown  # the clips overlap; each frame drawn once
    shared = _TrajectoryFrames(renderer)
    for traj, start, ms in sorted(clips, key=lambda clip: clip[:2]):  # as if drawn on its own
        own = renderer.frames(ms)
        assert all(
            np.array_equal(a, b) for a, b in zip(shared.of(traj, start, ms), own, strict=True)
        )
        # the cached clip plays those frames (compared decoded: x264's bytes for the same
        # frames are not the same on every machine, a byte of one frame's size apart)
        alone = write_clip(own, tmp_path / "alone.mp4", renderer.fps)
        cached, drawn = _decoded(fresh.path(fresh.key(ms))), _decoded(alone)
        assert len(cached) == len(drawn) == len(ms)
        for a, b in zip(cached, drawn, strict=True):
            assert np.abs(a.astype(int) - b.astype(int)).mean() < 1.0


def _decoded(path: Path) -> list[np.ndarray]:
    import av

    with av.open(str(path)) as container:
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]


def test_the_salt_is_known_without_a_renderer():
    # a trial whose clips are all cached builds no renderer: its salt comes from the task
    assert SimClipRenderer(TASK).clip_cache_salt == clip_cache_salt(TASK)
    assert clip_cache_salt("reaching-sim") != clip_cache_salt(TASK)
    assert clip_cache_salt("reaching-real") is None  # a camera's clips: never cached


def test_two_tasks_are_drawn_at_once_each_by_its_own_process(tmp_path):
    """``prepare_tasks`` (``dualguide prepare-clips --all``, as ``scripts/dev.sh serve``
    runs it): each task's every candidate clip in the cache, drawn by two processes; a
    task whose drawing fails is reported without stopping the other."""
    tiny = dict(pool_size=2, pool_horizon=12, fragment_length=6, cache_dir=str(tmp_path))
    configs = {
        TASK: preset(TASK).with_(**tiny),
        "reaching-sim": preset("reaching-sim").with_(**tiny),
    }
    results = prepare_tasks(
        list(configs), jobs=2, max_frames=MAX_FRAMES, cache_dir=tmp_path, show=False,
        configs=configs,
    )  # fmt: skip
    for task, config in configs.items():
        expected = clips_to_draw(task, max_frames=MAX_FRAMES, cache_dir=tmp_path, config=config)
        counts = results[task]  # (a clip two methods ask about is drawn once: "cached")
        assert counts["clips"] == len(expected) and counts["drawn"] > 0
        assert counts["drawn"] + counts["cached"] == len(expected)
        cache = clip_cache_for(SimClipRenderer(task), tmp_path)
        assert all(cache.has(moments) for _, _, moments in expected), task
        assert read_status(task, tmp_path)["percent"] == 100
    again = prepare_tasks(
        ["no-such-task", "reaching-sim"], jobs=2, max_frames=MAX_FRAMES, cache_dir=tmp_path,
        show=False, configs=configs,
    )  # fmt: skip
    assert "no-such-task" in again["no-such-task"]["error"]
    assert again["reaching-sim"]["drawn"] == 0 and again["reaching-sim"]["cached"] > 0


def test_study_prepare_draws_a_preference_studys_clips_before_its_first_queries(tmp_path):
    """``dualguide study prepare`` (as ``study create`` runs it) on a preference study:
    every candidate clip of its task's pool (the server's pool size) is in the machine's
    cache before the first query is made, and a second run draws nothing."""
    lb = bench_loopback()
    data, cache = tmp_path / "data", tmp_path / "cache"
    lb.make_study(data, "pairs", task=TASK, guidance="preference", budget=3, algos=["drpl"])
    env = {
        **os.environ,
        "DUALGUIDE_CACHE": str(cache),
        "DUALGUIDE_PREFERENCE_POOL_SIZE": "2",
        "DUALGUIDE_CLIP_CACHE": "1",
        "DUALGUIDE_PREPARE_CLIPS": "1",
        "DUALGUIDE_EVAL_EPISODES": "0",
        "DUALGUIDE_LEARNER_FACTORY": "",
    }

    def prepare_study() -> str:
        done = subprocess.run(
            [*CLI, "study", "prepare", "--study", "1", "--data-dir", str(data)],
            cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
        )  # fmt: skip
        assert done.returncode == 0, done.stderr[-3000:]
        return done.stdout

    out = prepare_study()
    # (a clip two methods can ask about counts once drawn, then as cached)
    found = re.search(rf"{TASK} preference clips: (\d+) drawn, (\d+) already cached", out)
    assert found and int(found[1]) > 0, out
    drawn, twice = int(found[1]), int(found[2])
    assert "first queries: 1 made" in out, out
    status = read_status(TASK, cache)
    assert status is not None and status["done"] == status["total"] == drawn + twice
    assert len(list((cache / "clips").glob("*/*.mp4"))) == drawn  # the first query's among them
    again = prepare_study()
    assert f"{TASK} preference clips: 0 drawn, {status['total']} already cached" in again, again
    assert "first queries: all made already" in again, again


class Recorded:
    """A background drawing as the supervisor sees it: running until ``done`` or killed."""

    def __init__(self, tasks):
        self.tasks, self.done, self.killed = list(tasks), False, False

    def poll(self):
        return 0 if self.done or self.killed else None

    def kill(self):
        self.killed = True

    terminate = kill

    def wait(self, timeout=None):
        return 0


def _supervisor(tmp_path, monkeypatch, **settings):
    """A real supervisor on a fresh SQLite file; the drawing processes it starts are
    recorded, not started (what ``prepare`` draws is tested above). Returns (supervisor,
    sessions, started, add_study)."""
    from app.core.config import Settings
    from app.db import make_engine, make_sessionmaker, upgrade_to_head
    from app.services.studies import ConditionSpec, StudySpec, create_study
    from app.workers import prepare_clips
    from app.workers.supervisor import Supervisor

    started: list[Recorded] = []

    def record(tasks, settings):
        started.append(Recorded(tasks))
        return started[-1]

    monkeypatch.setattr(prepare_clips, "prepare_in_background", record)
    settings = Settings(
        data_dir=tmp_path / "data",
        cache=tmp_path / "cache",
        clip_cache=True,
        prepare_clips=True,
        **settings,
    ).resolved()
    upgrade_to_head(settings.database_url)
    sessions = make_sessionmaker(make_engine(settings.database_url))

    def add(task, guidance, algos):
        spec = StudySpec(
            name=f"{task} {guidance} {len(started)}",
            task=task,
            guidance=guidance,
            conditions=[ConditionSpec(label=a, algo=a, budget=4) for a in algos],
            n_participants=1,
        )
        with sessions() as db:
            made = create_study(db, spec)
            db.commit()
            return made.participants[0].trials[0].id

    return Supervisor(settings, sessions), sessions, started, add


def test_the_server_starts_drawing_a_new_preference_studys_clips_at_its_next_tick(
    tmp_path, monkeypatch
):
    """The supervisor looks for tasks to draw whenever a study was added (a study made in
    the browser and tried at once)."""
    supervisor, sessions, started, add = _supervisor(
        tmp_path, monkeypatch, prepare_clips_ahead=False, prepare_first_queries=False
    )

    def tick():
        with sessions() as db:
            supervisor._prepare_clips(db)

    try:
        add("reaching-sim", "evaluative", ["ef-50", "dref"])
        tick()
        assert started == []  # an evaluative study's clips are not kept by content
        add(TASK, "preference", ["drpl", "drpl-ss"])
        tick()
        assert [r.tasks for r in started] == [[TASK]]
        tick()
        assert len(started) == 1  # once per task
        add("reaching-sim", "preference", ["drpl", "full_trajectory"])
        tick()
        assert len(started) == 1  # the first drawing still runs: the next one after it
        started[0].done = True
        tick()
        assert [r.tasks for r in started] == [[TASK], ["reaching-sim"]]
    finally:
        supervisor.lock.release()


def test_an_idle_server_draws_the_other_tasks_clips_ahead_and_stops_for_a_trial(
    tmp_path, monkeypatch
):
    """No preference study yet (the demo's evaluative one): once idle, the server draws
    every simulated task's clips not drawn here, its studies' task first; a queued trial
    stops it (the next idle time goes on); one that finished is not started again; a
    task whose cache is complete is not drawn."""
    from app.models import Trial, TrialStatus

    supervisor, sessions, started, add = _supervisor(
        tmp_path, monkeypatch, prepare_clips_ahead=True, prepare_first_queries=False
    )

    def idle():
        with sessions() as db:
            supervisor._use_idle_time(db, idle_s=0.0)

    try:
        trial = add("reaching-sim", "evaluative", ["ef-50", "dref"])
        _write_status(status_path("placing-sim", tmp_path / "cache"), 10, 10)  # drawn already
        idle()  # (the first look only notes the idle time's start)
        idle()
        assert [r.tasks for r in started] == [["reaching-sim", "lunar-lander"]]
        with sessions() as db:
            db.get(Trial, trial).status = TrialStatus.QUEUED
            db.commit()
        idle()
        assert started[0].killed and len(started) == 1  # the cores are the participant's
        with sessions() as db:
            db.get(Trial, trial).status = TrialStatus.PENDING
            db.commit()
        idle()
        idle()
        assert [r.tasks for r in started][1:] == [["reaching-sim", "lunar-lander"]]
        started[1].done = True
        idle()
        idle()
        assert len(started) == 2  # finished: not again
    finally:
        supervisor.lock.release()


def test_first_queries_and_a_studys_own_clips_come_before_the_drawing_ahead(tmp_path, monkeypatch):
    """While the server draws other tasks' clips ahead, a study added in the browser
    stops it: an evaluative one for its participants' first queries (made at the next idle
    look), a preference one for its task's clips (at the next tick)."""
    from app.workers import first_query

    supervisor, sessions, started, add = _supervisor(
        tmp_path, monkeypatch, prepare_clips_ahead=True, prepare_first_queries=True
    )
    making: list[list[int]] = []

    def make(trials, settings):
        making.append(list(trials))
        return Recorded(trials)

    monkeypatch.setattr(first_query, "prepare_in_background", make)

    def idle():
        with sessions() as db:
            supervisor._prepare_clips(db)
            supervisor._use_idle_time(db, idle_s=0.0)

    try:
        idle()
        idle()  # nothing to make first: the clips ahead
        assert [r.tasks for r in started] == [["lunar-lander", "reaching-sim", "placing-sim"]]
        trial = add("reaching-sim", "evaluative", ["ef-50", "dref"])
        idle()
        assert started[0].killed and making == [[trial]]
        supervisor._first_making.done = True
        idle()
        assert len(started) == 2 and not started[1].killed  # made: the clips ahead again
        add(TASK, "preference", ["drpl", "drpl-ss"])
        idle()
        assert started[1].killed and started[2].tasks == [TASK]  # the study's own first
    finally:
        supervisor.lock.release()

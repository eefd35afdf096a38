"""Render-ahead of query clips: frames drawn once, drawn while idle or in the background as
moments are recorded, and the cache bounded."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np
import pytest

from app.workers.render_ahead import RenderAhead, moments_of


class Snap:
    """A stand-in for an environment snapshot (an object with a value to draw)."""

    def __init__(self, value: int) -> None:
        self.value = value


class CountingRenderer:
    """Draws a snapshot as a frame filled with its value; counts what it draws."""

    fps = 5.0

    def __init__(self) -> None:
        self.drawn: list[int] = []

    def frames(self, snapshots: list) -> list[np.ndarray]:
        self.drawn += [s.value for s in snapshots]
        return [np.full((4, 4, 3), s.value, dtype=np.uint8) for s in snapshots]


def test_render_ahead_draws_each_moment_once() -> None:
    inner = CountingRenderer()
    ahead = RenderAhead(inner)
    snaps = [Snap(i) for i in range(6)]
    first = ahead.frames(snaps[:3])
    second = ahead.frames(snaps[2:5])  # starts where the previous clip ended
    assert [f[0, 0, 0] for f in first + second] == [0, 1, 2, 2, 3, 4]
    assert inner.drawn == [0, 1, 2, 3, 4]
    assert ahead.hits == 1
    # equal values but other objects are other moments: drawn, not confused
    ahead.frames([Snap(0)])
    assert inner.drawn[-1] == 0 and len(inner.drawn) == 6


@dataclass
class Moment:
    """A snapshot read as content (as a simulated scene's are)."""

    value: int


class SceneRenderer(CountingRenderer):
    """Draws the same frame from the same content (it declares a clip cache salt)."""

    clip_cache_salt = "test-scene"


def test_a_scene_renderer_draws_moments_of_the_same_content_once() -> None:
    inner = SceneRenderer()
    ahead = RenderAhead(inner)
    ahead.frames([Moment(1), Moment(2)])
    # other objects of the same content (another look-ahead branch's steps): not drawn again
    frames = ahead.frames([Moment(2), Moment(3)])
    assert [f[0, 0, 0] for f in frames] == [2, 3]
    assert inner.drawn == [1, 2, 3] and ahead.hits == 1
    ahead.idle(0.0)
    ahead.prefetch([Moment(1), Moment(4)])  # only 4 is left to draw ahead
    ahead.idle(0.2)
    assert inner.drawn == [1, 2, 3, 4]
    # a snapshot that cannot be read as content goes by the object
    ahead.frames([Snap(5)])
    ahead.frames([Snap(5)])
    assert inner.drawn == [1, 2, 3, 4, 5, 5]


def test_render_ahead_uses_idle_time_for_the_pool() -> None:
    inner = CountingRenderer()
    ahead = RenderAhead(inner)

    class Trajectory:
        def __init__(self, values: range) -> None:
            self.snapshots = [Snap(v) for v in values]

    class Pool:
        trajectories = [Trajectory(range(0, 4)), Trajectory(range(10, 14))]

    class Learner:  # a trial learner offering its pool's moments (OffersMoments)
        def moments(self):  # noqa: ANN202
            return (s for t in Pool.trajectories for s in t.snapshots)

    ahead.set_source(moments_of(Learner()))
    ahead.idle(0.5)  # the person watches: the whole pool gets drawn
    assert sorted(inner.drawn) == [0, 1, 2, 3, 10, 11, 12, 13]
    assert ahead.ahead == 8
    segment = Pool.trajectories[1].snapshots[1:3]
    frames = ahead.frames(segment)  # the next query: nothing left to draw
    assert [f[0, 0, 0] for f in frames] == [11, 12] and len(inner.drawn) == 8
    assert moments_of(object()) is None


def test_render_ahead_cache_is_bounded() -> None:
    inner = CountingRenderer()
    ahead = RenderAhead(inner, capacity=3)
    snaps = [Snap(i) for i in range(5)]
    ahead.frames(snaps)
    assert len(ahead._cache) == 3
    ahead.frames(snaps[:1])  # evicted: drawn again
    assert inner.drawn[-1] == 0
    ahead.prefetch([snaps[1]])
    ahead.idle(0.05)
    assert inner.drawn[-1] == 1 and ahead.ahead == 1


def test_render_ahead_waits_for_a_spare_core() -> None:
    inner = CountingRenderer()
    busy = [True]
    ahead = RenderAhead(inner, spare=lambda: not busy[0])
    ahead.prefetch([Snap(1), Snap(2)])
    ahead.idle(0.05)  # other learners use the cores: nothing drawn ahead
    assert inner.drawn == []
    busy[0] = False
    ahead._spare_at = 0.0  # the next check asks again (normally every 2 s)
    ahead.idle(0.2)
    assert sorted(inner.drawn) == [1, 2]


class GatedRenderer(CountingRenderer):
    """A CountingRenderer whose first frame waits for ``go``; notes each frame's thread."""

    draws_beside = True  # (as MuJoCo's frames: worth a thread beside the learner)

    def __init__(self) -> None:
        super().__init__()
        self.go = threading.Event()
        self.threads: list[str] = []

    def frames(self, snapshots: list) -> list[np.ndarray]:
        self.go.wait(5.0)
        self.threads += [threading.current_thread().name] * len(snapshots)
        return super().frames(snapshots)


def _until(check, timeout_s: float = 5.0) -> None:  # noqa: ANN001
    deadline = time.monotonic() + timeout_s
    while not check():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


def test_draw_soon_draws_in_the_background_and_the_clip_takes_its_frames() -> None:
    inner = GatedRenderer()
    ahead = RenderAhead(inner)
    snaps = [Snap(i) for i in range(4)]
    inner.go.set()
    for snap in snaps[:3]:  # the learner's steps, one moment each
        ahead.draw_soon(snap)
    _until(lambda: ahead.soon == 3)
    assert set(inner.threads) == {"render-ahead"}
    frames = ahead.frames(snaps)  # the query: three frames ready, the last one drawn here
    assert [f[0, 0, 0] for f in frames] == [0, 1, 2, 3]
    assert inner.drawn == [0, 1, 2, 3] and ahead.hits == 3
    assert inner.threads[-1] == threading.current_thread().name
    ahead.close()
    ahead.draw_soon(Snap(9))  # closed: nothing more is drawn
    time.sleep(0.05)
    assert 9 not in inner.drawn


def test_draw_soon_keeps_only_the_last_moments_and_never_draws_one_twice() -> None:
    inner = GatedRenderer()
    ahead = RenderAhead(inner)
    snaps = [Snap(i) for i in range(6)]
    ahead.draw_soon(snaps[0])  # the thread takes it and waits in the renderer
    _until(lambda: not ahead._soon)
    for snap in snaps[1:]:
        ahead.draw_soon(snap, keep=2)  # a clip shows its last 2 moments: 1-3 are dropped
    inner.go.set()
    frames = ahead.frames(snaps[4:])  # asked while the thread may still be drawing
    assert [f[0, 0, 0] for f in frames] == [4, 5]
    ahead.close()
    assert sorted(inner.drawn) == [0, 4, 5]  # each drawn once, by whichever thread came first


@pytest.mark.parametrize("task", ["reaching-sim", "lunar-lander"])
def test_draw_soon_frames_of_a_real_scene_equal_frames_drawn_at_the_query(task: str) -> None:
    # The real renderers: MuJoCo on Mesa's EGL (the GL context moves between the threads),
    # and Box2D drawn with pygame.
    from app.workers.learners import SimClipRenderer

    renderer = SimClipRenderer(task)
    assert renderer.draws_beside is (task != "lunar-lander")
    renderer.draws_beside = True  # drawn in the thread either way here: the frames must agree
    ahead = RenderAhead(renderer)
    env = renderer.env  # any env of the task makes moments the renderer can draw
    import sim

    learner_env = sim.make(task)
    learner_env.reset(seed=3)
    snaps = []
    for _ in range(3):
        learner_env.step(learner_env.action_space.sample() * 0 + 0.5)
        snaps.append(learner_env.snapshot())
        ahead.draw_soon(snaps[-1])
    _until(lambda: ahead.soon == 3, timeout_s=60.0)
    drawn_behind = ahead.frames(snaps)
    ahead.close()
    drawn_here = RenderAhead(renderer).frames(snaps)  # a fresh cache: drawn in this thread
    for a, b in zip(drawn_behind, drawn_here, strict=True):
        assert a.ndim == 3 and a.shape[2] == 3
        assert np.array_equal(a, b)
    assert not np.array_equal(drawn_here[0], drawn_here[2])  # the arm moved
    learner_env.close()
    env.close()


@pytest.mark.parametrize("why", ["no spare core", "a renderer that holds Python's lock"])
def test_draw_soon_leaves_the_frames_to_the_query(why: str) -> None:
    inner = GatedRenderer()
    inner.go.set()
    if why == "no spare core":
        ahead = RenderAhead(inner, spare=lambda: False)  # other learners use every core
    else:
        inner.draws_beside = False  # e.g. Box2D drawn with pygame
        ahead = RenderAhead(inner)
    snaps = [Snap(1), Snap(2)]
    for snap in snaps:
        ahead.draw_soon(snap)
    time.sleep(0.05)
    assert inner.drawn == [] and ahead.soon == 0 and ahead._thread is None
    ahead.frames(snaps)  # drawn at the query, in the asking thread
    assert inner.drawn == [1, 2] and set(inner.threads) == {threading.current_thread().name}


def test_a_frame_that_fails_in_the_thread_is_drawn_and_raises_at_the_query() -> None:
    class Failing(GatedRenderer):
        def frames(self, snapshots: list) -> list[np.ndarray]:
            if threading.current_thread().name == "render-ahead":
                raise RuntimeError("EGL went away")
            return super().frames(snapshots)

    inner = Failing()
    inner.go.set()
    ahead = RenderAhead(inner)
    snap = Snap(4)
    ahead.draw_soon(snap)
    _until(lambda: ahead.failed == 1)
    assert ahead.frames([snap])[0][0, 0, 0] == 4 and inner.drawn == [4]
    ahead.close()


def test_spare_core_counts_the_trials_participants_are_on(tmp_path, monkeypatch) -> None:
    # two cores: a spare one while at most one participant's trial runs; a trial started
    # ahead of its participant (they are still on the previous one) only waits: not counted
    from app.db import make_engine, make_sessionmaker, upgrade_to_head
    from app.services.studies import StudySpec, create_study
    from app.status import Phase
    from app.workers import render_ahead as module

    monkeypatch.setattr(module.os, "cpu_count", lambda: 2)
    url = f"sqlite:///{tmp_path / 'spare.db'}"
    upgrade_to_head(url)
    sessions = make_sessionmaker(make_engine(url))
    with sessions() as db:
        study = create_study(db, StudySpec(name="spare", budget=20, n_participants=2))
        first, second = study.participants
        for p in (first, second):
            p.phase, p.current_position = Phase.TRIAL, 0
        first.trials[0].status = "running"
        first.trials[1].status = "running"  # started ahead: first is still on trial 0
        db.commit()
        spare = module.spare_core(sessions)
        assert spare() is True
        second.trials[0].status = "running"  # a second participant's learner: none spare
        db.commit()
        assert spare() is False
        second.phase = Phase.INSTRUCTIONS  # not on it yet: it only waits for them
        db.commit()
        assert spare() is True

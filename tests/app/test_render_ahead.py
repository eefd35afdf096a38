"""Render-ahead of query clips: frames drawn once, drawn while idle, and the cache bounded."""

from __future__ import annotations

import numpy as np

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

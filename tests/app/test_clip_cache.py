"""Preference clips kept by content: a pool loaded afresh (new objects, same moments) finds
the clips an earlier trial drew, and the look-ahead takes them without drawing.

Real pool (a tiny Lunar-Lander one, pickled and loaded twice) and real H.264 clips; the
renderer is a stand-in that draws flat frames and counts them (what is checked is what gets
drawn and which files exist, not the pictures).
"""

from __future__ import annotations

import numpy as np
import pytest

from app.workers.clip_cache import ClipCache, clip_cache_for, salt_of
from app.workers.look_ahead import LookAhead
from app.workers.render_ahead import RenderAhead
from learners.preference import load_or_collect_pool

TASK = "lunar-lander"


class CountingRenderer:
    fps = 10.0
    clip_cache_salt = "test|flat|32x32"

    def __init__(self) -> None:
        self.drawn = 0

    def frames(self, snapshots: list) -> list[np.ndarray]:
        self.drawn += len(snapshots)
        return [np.full((32, 32, 3), 100, dtype=np.uint8) for _ in snapshots]


class CameraRenderer:  # a real arm's camera: no salt, never cached
    fps = 5.0

    def frames(self, snapshots: list) -> list[np.ndarray]:
        return [np.zeros((8, 8, 3), dtype=np.uint8) for _ in snapshots]


@pytest.fixture(scope="module")
def pools(tmp_path_factory):
    cache = tmp_path_factory.mktemp("pools")
    first = load_or_collect_pool(TASK, n=4, seed=0, cache_dir=cache, horizon=60, progress=False)
    again = load_or_collect_pool(TASK, n=4, seed=0, cache_dir=cache, horizon=60, progress=False)
    return first, again


def moments(pool, traj: int) -> list:
    return list(pool.trajectories[traj].snapshots[-10:])


def test_the_key_is_the_content_not_the_objects(pools, tmp_path):
    first, again = pools
    assert first.trajectories[0].snapshots[0] is not again.trajectories[0].snapshots[0]
    cache = ClipCache(tmp_path, "salt")
    assert cache.key(moments(first, 0)) == cache.key(moments(again, 0))
    assert cache.key(moments(first, 0)) != cache.key(moments(first, 1))
    assert ClipCache(tmp_path, "other").key(moments(first, 0)) != cache.key(moments(first, 0))


def test_store_then_copy_gives_the_same_file_and_a_miss_says_so(pools, tmp_path):
    first, again = pools
    cache = ClipCache(tmp_path / "cache", "salt")
    clip = tmp_path / "drawn.mp4"
    clip.write_bytes(b"an encoded clip")
    assert not cache.copy_to(moments(again, 0), tmp_path / "out.mp4")
    cache.store(moments(first, 0), clip)
    assert cache.has(moments(again, 0)) and not cache.has(moments(again, 1))
    assert cache.copy_to(moments(again, 0), tmp_path / "q" / "out.mp4")
    assert (tmp_path / "q" / "out.mp4").read_bytes() == b"an encoded clip"
    assert cache.hits == 1 and cache.stored == 1


def test_only_renderers_with_a_salt_are_cached(tmp_path):
    assert salt_of(RenderAhead(CountingRenderer())) == CountingRenderer.clip_cache_salt
    assert clip_cache_for(RenderAhead(CameraRenderer()), tmp_path) is None
    made = clip_cache_for(CountingRenderer(), tmp_path)
    assert made is not None and made.folder == tmp_path / "clips"


def test_look_ahead_takes_a_cached_clip_without_drawing(pools, tmp_path):
    first, again = pools
    cache = ClipCache(tmp_path / "cache", CountingRenderer.clip_cache_salt)
    drew = CountingRenderer()
    one = LookAhead(None, drew, tmp_path / "ahead-1", max_frames=10, cache=lambda: cache)
    list(one._clip(1, moments(first, 2)))
    assert drew.drawn == 10 and cache.stored == 1
    # another trial (the pool loaded afresh), the same fragment: no frame drawn
    fresh = CountingRenderer()
    two = LookAhead(None, fresh, tmp_path / "ahead-2", max_frames=10, cache=lambda: cache)
    list(two._clip(1, moments(again, 2)))
    assert fresh.drawn == 0 and cache.hits == 1
    ready = two.take(moments(again, 2))
    assert ready is not None and ready.stat().st_size > 0
    assert ready.read_bytes() == one.take(moments(first, 2)).read_bytes()

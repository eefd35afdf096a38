"""Prepared preference clips: every fragment a learner asks about is in the cache first.

Real Lunar-Lander pool (a tiny one, collected here), real renderer (gymnasium's, via
``SimClipRenderer``), real H.264 clips, real DRPL / DRPL-SS / full_trajectory learners
asking the synthetic oracle.
"""

from __future__ import annotations

import pytest

from app.workers.clip_cache import clip_cache_for
from app.workers.learners import SimClipRenderer, clip_cache_salt
from app.workers.prepare_clips import prepare, read_status
from learners.preference import TRUE_THETA, PreferenceLearner, PreferenceOracle, preset
from learners.preference.pool import config_pool

TASK = "lunar-lander"
MAX_FRAMES = 8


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


@pytest.mark.parametrize("method", ["drpl", "drpl-ss", "full_trajectory"])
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


def test_the_salt_is_known_without_a_renderer():
    # a trial whose clips are all cached builds no renderer: its salt comes from the task
    assert SimClipRenderer(TASK).clip_cache_salt == clip_cache_salt(TASK)
    assert clip_cache_salt("reaching-sim") != clip_cache_salt(TASK)
    assert clip_cache_salt("reaching-real") is None  # a camera's clips: never cached

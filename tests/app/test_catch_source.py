"""The real trials' catch material (``app.workers.learners.SimCatchSource``) on Reaching-Sim.

Evaluative: a scripted clip carries the scene-graph vector of the moment it ends (what a
learner's query carries), checked against the environment put back at that moment.
Preference: a catch pair is two of the fragments the trial's learner compares (the same
lengths as its queries' clips), the first with the larger true reward.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import sim
from app.contracts.spec import CatchClip
from app.workers.learners import SimCatchSource
from learners.preference import load_or_collect_pool, preset, true_theta
from learners.preference.query_strategies import query_fragments
from sim.catalog import scene_graph_names


def test_scripted_clip_carries_the_abstract_state_where_it_ends() -> None:
    spec = SimpleNamespace(task="reaching-sim")
    source = SimCatchSource(spec, trial_learner=None)
    env = sim.make("reaching-sim")
    seen = set()
    try:
        for i, success in enumerate([True, False] * 3):
            clip = source.scripted_clip(success, np.random.default_rng(i))
            assert isinstance(clip, CatchClip) and len(clip.snapshots) >= 2
            g = np.asarray(clip.abstract_state)
            assert g.dtype == bool and g.shape == (len(scene_graph_names("reaching-sim")),)
            env.restore(clip.snapshots[-1])
            assert np.array_equal(g, env.scene_graph()), (g, env.scene_graph())
            seen.add(tuple(g))
    finally:
        env.close()
    assert len(seen) > 1  # (the vector of each clip's own end, not one constant)


@pytest.mark.parametrize("method", ["drpl", "drpl-ss", "random_fragment"])
def test_clear_pair_is_two_of_the_learners_fragments(method: str) -> None:
    config = preset("reaching-sim")
    pool = load_or_collect_pool("reaching-sim", progress=False)
    learner = SimpleNamespace(pool=pool, method=method, config=config)
    source = SimCatchSource(SimpleNamespace(task="reaching-sim"), SimpleNamespace(learner=learner))
    fragments = query_fragments(method, pool, config)
    keys = {fragments.key(i) for i in range(len(fragments))}
    theta = np.asarray(true_theta("reaching-sim"), dtype=float)
    for i in range(10):
        better, worse = source.clear_pair(np.random.default_rng(i))
        for segment in (better, worse):
            meta = segment.meta
            assert (meta["trajectory"], meta["start"], meta["end"]) in keys
            assert len(segment.snapshots) == meta["end"] - meta["start"]
            if method != "drpl-ss":  # windows: the fragment length (a short trajectory: all)
                assert len(segment.snapshots) <= config.fragment_length
        assert float(better.features @ theta) > float(worse.features @ theta)

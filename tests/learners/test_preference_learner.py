"""Preference learners on a real (tiny) Lunar-Lander pool: Eq. 2, budgets, DRPL, resume."""

import json

import numpy as np
import pytest

from learners.preference import (
    TRUE_THETA,
    PreferenceLearner,
    PreferenceOracle,
    QuerySkipped,
    ScriptedPreferenceTeacher,
    feature_spec,
    load_or_collect_pool,
    preset,
)
from learners.preference.query_strategies import make_strategy
from learners.preference.trajectory import Trajectory, TrajectoryPool
from learners.teacher import Segment

TASK = "lunar-lander"


@pytest.fixture(scope="module")
def pool(tmp_path_factory):
    # A real pool, collected from sim's Lunar-Lander with the documented policy mix.
    return load_or_collect_pool(
        TASK,
        n=9,
        seed=0,
        cache_dir=tmp_path_factory.mktemp("pools"),
        horizon=120,
        progress=False,
    )


@pytest.fixture()
def config():
    return preset(TASK).with_(queries=12, candidate_pairs=300, burnin=50, thin=5, num_samples=40)


class CountingTeacher(PreferenceOracle):
    def __init__(self, theta):
        super().__init__(theta)
        self.calls: list[tuple[Segment, Segment]] = []

    def compare(self, a, b):
        self.calls.append((a, b))
        return super().compare(a, b)


def test_pool_features_are_the_scene_graph_summed(pool):
    import sim

    env = sim.make(TASK)
    spec = feature_spec(TASK)
    t = pool.trajectories[0]
    g = np.array([env.scene_graph(s, a) for s, a in zip(t.states, t.actions, strict=True)])
    phi = spec.phi(g, t.states, t.actions, env.scene_graph_names)
    np.testing.assert_allclose(phi, t.phi, rtol=1e-12, atol=1e-12)
    # features() differences a cumulative sum: another summation order than sum().
    np.testing.assert_allclose(
        pool.features(0, 3, 17), phi[3:17].sum(axis=0), rtol=1e-9, atol=1e-9
    )  # Eq. 2
    assert {tr.policy for tr in pool.trajectories} == {"random", "biased", "scripted"}


def test_oracle_answers_follow_eq2(pool):
    theta = TRUE_THETA[TASK]
    oracle = PreferenceOracle(theta)
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(40):
        i, j = rng.integers(len(pool), size=2)
        a = pool.segment(int(i), 0, len(pool.trajectories[i]))
        b = pool.segment(int(j), 0, min(30, len(pool.trajectories[j])))
        r_a = theta @ pool.trajectories[i].phi.sum(axis=0)
        r_b = theta @ pool.trajectories[j].phi[:30].sum(axis=0)
        q = oracle.compare(a, b)
        assert q == (0 if r_a > r_b else 1)
        seen.add(q)
    assert seen == {0, 1}


def test_scripted_teacher_noise_models(pool):
    theta = TRUE_THETA[TASK]
    a, b = pool.segment(0, 0, 20), pool.segment(1, 0, 20)
    truth = PreferenceOracle(theta).compare(a, b)
    assert ScriptedPreferenceTeacher(theta, eps_mistake=1.0).compare(a, b) == 1 - truth
    with pytest.raises(QuerySkipped):
        ScriptedPreferenceTeacher(theta, skip_threshold=1e9).compare(a, b)
    spec = feature_spec(TASK)
    myopic = ScriptedPreferenceTeacher(
        theta, gamma=0.5, spec=spec, scene_graph_names=pool.scene_graph_names
    )
    phi = pool.trajectories[0].phi[:20] @ theta
    assert myopic.segment_return(a) == pytest.approx(phi @ 0.5 ** np.arange(19, -1, -1))


@pytest.mark.parametrize("method", ["drpl", "drpl-ss", "random_fragment", "full_trajectory"])
def test_each_method_respects_the_query_budget(pool, config, method):
    teacher = CountingTeacher(TRUE_THETA[TASK])
    reports = []
    learner = PreferenceLearner(TASK, method, teacher, config=config, seed=1, pool=pool)
    theta = learner.run(progress=reports.append)
    assert len(teacher.calls) == config.queries == learner.queries
    assert [r["queries"] for r in reports] == list(range(1, config.queries + 1))
    assert all(-1.0 <= r["alignment"] <= 1.0 and len(r["theta"]) == pool.dim for r in reports)
    assert np.linalg.norm(theta) == pytest.approx(1.0)
    a, b = teacher.calls[0]
    assert a.snapshots and len(a.snapshots) == len(a.states)  # the web teacher can render
    with pytest.raises(RuntimeError, match="budget"):
        learner.step()


def test_drpl_candidates_differ_along_their_dimension(pool, config):
    strategy = make_strategy("drpl", pool, config)
    rng = np.random.default_rng(0)
    assert len(strategy.queryable) >= 4
    for d in strategy.queryable:
        i, j = strategy.candidates(d, rng)
        assert len(i) > 0
        f = strategy.fragments.features
        assert np.all(f[i, d] != f[j, d])


def test_drpl_asks_dimension_by_dimension(pool, config):
    cfg = config.with_(queries_per_dimension=3, queries=9)
    learner = PreferenceLearner(
        TASK, "drpl", PreferenceOracle(TRUE_THETA[TASK]), config=cfg, seed=0, pool=pool
    )
    learner.run()
    dims = learner.strategy.dims_used
    assert dims == [learner.strategy.queryable[k // 3] for k in range(9)]
    for rec, d in zip(learner.answers, dims, strict=True):
        assert pool.features(*rec["a"])[d] != pool.features(*rec["b"])[d]


def test_drpl_ss_fragments_are_scene_graph_segments(pool, config):
    segs = pool.scene_graph_segments(config.segment_min_length, config.segment_max_length)
    for k in range(len(segs)):
        t, s, e = segs.key(k)
        g = pool.trajectories[t].abstract_states
        assert e - s <= config.segment_max_length
        # no clip shorter than the minimum (a one-frame clip cannot be judged), unless the
        # whole trajectory is
        assert e - s >= config.segment_min_length or (s == 0 and e == len(g))
        # each segment starts at a change of abstract state, a split, or the episode start
        assert s == 0 or np.any(g[s] != g[s - 1]) or (k > 0 and segs.key(k - 1)[2] == s)


def _runs_pool(*runs_per_trajectory: list[int]) -> TrajectoryPool:
    """A pool whose trajectories have runs of these lengths with one abstract state each."""
    trajectories = []
    for runs in runs_per_trajectory:
        g = np.concatenate([np.full((n, 1), k % 2, dtype=bool) for k, n in enumerate(runs)])
        T = len(g)
        trajectories.append(
            Trajectory(
                states=np.zeros((T, 1)),
                actions=np.zeros((T, 1)),
                abstract_states=g,
                phi=np.ones((T, 1)),
                snapshots=[None] * T,
                env_rewards=np.zeros(T),
            )
        )
    return TrajectoryPool("toy", trajectories, ["f"], ["g"])


def test_drpl_ss_segments_merge_short_runs_and_split_long_ones_evenly():
    # runs (hand-made): [5, 1] -> the short last run joins the one before: (0, 6)
    # [1, 4] -> the short first run joins the next: (0, 5)
    # [30] with at most 25 -> two even pieces (0, 15), (15, 30), not 25 + 5
    # [2] -> shorter than the minimum as a whole: kept whole
    # [4, 2, 26] -> (0, 4), then 2 joins the 26 (28 steps): (4, 18), (18, 32)
    pool = _runs_pool([5, 1], [1, 4], [30], [2], [4, 2, 26])
    segs = pool.scene_graph_segments(3, 25)
    assert [segs.key(k) for k in range(len(segs))] == [
        (0, 0, 6),
        (1, 0, 5),
        (2, 0, 15),
        (2, 15, 30),
        (3, 0, 2),
        (4, 0, 4),
        (4, 4, 18),
        (4, 18, 32),
    ]


def test_resume_from_saved_state_asks_the_same_queries(pool, config):
    oracle = PreferenceOracle(TRUE_THETA[TASK])
    full = PreferenceLearner(TASK, "drpl", oracle, config=config, seed=5, pool=pool)
    full.run()
    part = PreferenceLearner(TASK, "drpl", oracle, config=config, seed=5, pool=pool)
    for _ in range(5):
        part.step()
    state = json.loads(json.dumps(part.state_dict()))  # what a worker stores
    resumed = PreferenceLearner.from_state(state, oracle, pool=pool)
    assert resumed.queries == 5
    resumed.run()
    assert resumed.answers == full.answers
    assert np.allclose(resumed.estimate(), full.estimate())


def test_drpl_variance_order_visits_each_dimension_once_per_cycle(pool, config):
    cfg = config.with_(queries_per_dimension=1, dimension_order="variance")
    strategy = make_strategy("drpl", pool, cfg)
    n = len(strategy.queryable)
    learner = PreferenceLearner(
        TASK, "drpl", PreferenceOracle(TRUE_THETA[TASK]), config=cfg.with_(queries=n), pool=pool
    )
    learner.run()
    assert sorted(learner.strategy.dims_used) == sorted(strategy.queryable)


def test_drpl_rarest_order_starts_with_the_rarest_feature(pool, config):
    cfg = config.with_(queries_per_dimension=2, dimension_order="rarest")
    strategy = make_strategy("drpl", pool, cfg)
    phi = np.concatenate([t.phi for t in pool.trajectories])
    steps_on = {d: int(np.count_nonzero(phi[:, d])) for d in strategy.queryable}
    rarest = min(steps_on, key=lambda d: (steps_on[d], d))
    n = len(strategy.queryable)
    learner = PreferenceLearner(
        TASK, "drpl", PreferenceOracle(TRUE_THETA[TASK]), config=cfg.with_(queries=2 * n), pool=pool
    )
    learner.run()
    rest = [d for d in strategy.queryable if d != rarest]
    assert learner.strategy.dims_used == [d for d in [rarest, *rest] for _ in range(2)]


def test_drpl_isolate_candidates_differ_along_their_dimension_only(pool, config):
    loose = make_strategy("drpl", pool, config)
    strict = make_strategy("drpl", pool, config.with_(drpl_candidates="isolate"))
    f = strict.fragments.features
    isolated_somewhere = False
    for d in strict.queryable:
        i, j = strict.candidates(d, np.random.default_rng(3))
        li, lj = loose.candidates(d, np.random.default_rng(3))
        diff, ldiff = np.abs(f[i] - f[j]), np.abs(f[li] - f[lj])
        others, lothers = np.delete(diff, d, axis=1), np.delete(ldiff, d, axis=1)
        assert len(i) > 0 and np.all(diff[:, d] > 0)
        if np.any(lothers.max(axis=1) == 0):  # the same draws held an isolating pair
            assert np.all(others.max(axis=1) == 0)
            isolated_somewhere = True
        else:
            assert np.all(diff[:, d] >= others.max(axis=1)) or len(i) == len(li)
        assert len(i) <= len(li)
    assert isolated_somewhere

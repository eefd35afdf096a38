"""DREF's query rule (Algorithm 1) against UCB ranks computed by hand."""

import math

import numpy as np
import pytest

from learners.evaluative.config import PRESETS
from learners.evaluative.strategies import DrefQuery, ProbabilisticQuery, make_strategy

G_A = np.array([1, 0, 0], dtype=bool)
G_B = np.array([0, 1, 0], dtype=bool)
G_C = np.array([0, 0, 1], dtype=bool)


def test_new_states_rank_first_until_feedback_arrives():
    dref = DrefQuery(rank_threshold=0, ucb_c=0.5)
    assert dref.ucb_rank(G_A) == 0  # nothing known: every score is 0
    assert dref.should_query(G_A)
    dref.observe(G_A, +1, predicted=0.2)  # |1 - 0.2| = 0.8
    # n(A) = 1, N = 1: UCB(A) = 0.8 + 0.5 sqrt(2/2) = 1.3; UCB(B) = 0 + 0.5 sqrt(2) = 0.707
    assert dref.ucb_rank(G_B) == 1
    assert not dref.should_query(G_B)
    assert dref.ucb_rank(G_A) == 0


def test_ucb_ranks_match_hand_computation_under_the_earlier_rules():
    c = 0.2
    # This project's rules before the authors': Y ignored, every seen state ranked.
    dref = DrefQuery(rank_threshold=1, ucb_c=c, count_no_feedback=False, rank_over_feedback=False)
    for g in (G_A, G_B, G_C):
        dref.ucb_rank(g)  # visit all three
    dref.observe(G_A, +1, predicted=0.9)  # err 0.1
    dref.observe(G_A, -1, predicted=0.5)  # err 1.5 -> aRPE(A) = 0.8, n = 2
    dref.observe(G_B, -1, predicted=-0.8)  # err 0.2 -> aRPE(B) = 0.2, n = 1
    dref.observe(G_B, 0, predicted=5.0)  # no feedback: ignored
    n_total = 3
    hand = {
        "A": 0.8 + c * math.sqrt(2 * n_total / 3),  # 0.8 + 0.2828 = 1.083
        "B": 0.2 + c * math.sqrt(2 * n_total / 2),  # 0.2 + 0.3464 = 0.546
        "C": 0.0 + c * math.sqrt(2 * n_total / 1),  # 0.4899
    }
    np.testing.assert_allclose(dref.ucb(), [hand["A"], hand["B"], hand["C"]], rtol=1e-12)
    assert dref.total_feedback == 3
    assert [dref.ucb_rank(g) for g in (G_A, G_B, G_C)] == [0, 1, 2]
    assert dref.should_query(G_A) and dref.should_query(G_B) and not dref.should_query(G_C)
    np.testing.assert_allclose(dref.arpe, [0.8, 0.2, 0.0])


def test_ties_do_not_push_a_state_down():
    dref = DrefQuery(rank_threshold=0, ucb_c=0.1)
    for g in (G_A, G_B, G_C):
        assert dref.ucb_rank(g) == 0  # all equal: none strictly higher


def test_state_dict_round_trip_keeps_ranks():
    dref = DrefQuery(rank_threshold=1, ucb_c=0.3)
    dref.ucb_rank(G_C)
    dref.observe(G_A, 1, 0.0)
    dref.observe(G_B, -1, 0.5)
    copy = DrefQuery(rank_threshold=1, ucb_c=0.3)
    copy.load_state_dict(dref.state_dict())
    np.testing.assert_allclose(copy.ucb(), dref.ucb())
    assert [copy.ucb_rank(g) for g in (G_A, G_B, G_C)] == [
        dref.ucb_rank(g) for g in (G_A, G_B, G_C)
    ]


def test_presets_give_table4_k_and_c():
    assert (PRESETS["lunar-lander"].rank_threshold, PRESETS["lunar-lander"].ucb_c) == (60, 0.2)
    assert (PRESETS["reaching-sim"].rank_threshold, PRESETS["reaching-sim"].ucb_c) == (2, 0.1)
    assert (PRESETS["placing-sim"].rank_threshold, PRESETS["placing-sim"].ucb_c) == (4, 0.2)
    dref = make_strategy("dref", PRESETS["reaching-sim"], seed=0)
    assert isinstance(dref, DrefQuery) and dref.rank_threshold == 2


def test_ef_strategy_probability_and_seed():
    ef = make_strategy("ef-25", PRESETS["lunar-lander"], seed=3)
    assert isinstance(ef, ProbabilisticQuery) and ef.probability == 0.25
    asks = [ef.should_query(G_A) for _ in range(4000)]
    assert 0.22 < np.mean(asks) < 0.28
    again = make_strategy("ef-25", PRESETS["lunar-lander"], seed=3)
    assert [again.should_query(G_A) for _ in range(4000)] == asks


def test_no_feedback_counts_as_a_feedback_of_zero():
    """The authors' rule: an answered Y (h = 0) updates n(g), N and aRPE(g) with |0 - H|."""
    c = 0.2
    dref = DrefQuery(rank_threshold=1, ucb_c=c)  # the default: the authors' rules
    for g in (G_A, G_B, G_C):
        dref.ucb_rank(g)
    dref.observe(G_A, +1, predicted=0.9)  # err 0.1
    dref.observe(G_A, -1, predicted=0.5)  # err 1.5 -> aRPE(A) = 0.8, n = 2
    dref.observe(G_B, -1, predicted=-0.8)  # err 0.2
    dref.observe(G_B, 0, predicted=5.0)  # Y: err |0 - 5| = 5 -> aRPE(B) = 2.6, n = 2
    assert dref.total_feedback == 4
    np.testing.assert_allclose(dref.counts, [2, 2, 0])
    np.testing.assert_allclose(dref.arpe, [0.8, 2.6, 0.0])
    n_total = 4
    hand = [
        0.8 + c * math.sqrt(2 * n_total / 3),  # 0.8 + 0.3266 = 1.1266
        2.6 + c * math.sqrt(2 * n_total / 3),  # 2.9266
        0.0 + c * math.sqrt(2 * n_total / 1),  # 0.5657
    ]
    np.testing.assert_allclose(dref.ucb(), hand, rtol=1e-12)
    # B now tops A; C (never told) has two told states above it.
    assert [dref.ucb_rank(g) for g in (G_A, G_B, G_C)] == [1, 0, 2]
    assert dref.should_query(G_A) and dref.should_query(G_B) and not dref.should_query(G_C)


def test_rank_counts_only_states_that_have_had_feedback():
    """Untold states score c sqrt(2N) each; the authors' rank does not count them."""
    c = 0.2
    g_d, g_e = np.array([1, 1, 0], dtype=bool), np.array([0, 1, 1], dtype=bool)
    rules = {"authors": {}, "seen": {"rank_over_feedback": False}}
    ranks = {}
    for name, kw in rules.items():
        dref = DrefQuery(rank_threshold=2, ucb_c=c, **kw)
        dref.observe(G_A, +1, predicted=0.0)  # err 1 -> aRPE(A) = 1
        dref.observe(G_B, -1, predicted=-1.0)  # err 0 -> aRPE(B) = 0
        dref.ucb_rank(G_C), dref.ucb_rank(g_d), dref.ucb_rank(g_e)  # seen, never told
        # N = 2: UCB(A) = 1 + 0.2 sqrt(4 / 2) = 1.2828, UCB(B) = 0.2 sqrt(2) = 0.2828,
        # UCB(C) = UCB(D) = UCB(E) = 0.2 sqrt(4 / 1) = 0.4.
        r2 = math.sqrt(2)
        np.testing.assert_allclose(dref.ucb(), [1 + 0.2 * r2, 0.2 * r2, 0.4, 0.4, 0.4], rtol=1e-12)
        ranks[name] = (dref.ucb_rank(G_B), dref.should_query(G_B))
    assert ranks["authors"] == (1, True)  # above B: A only
    assert ranks["seen"] == (4, False)  # above B: A, C, D, E


def test_the_abstract_state_comes_from_the_observation_after_the_step():
    """Reaching-Sim: one step from just in front of the blue line into the target area.

    Table 2's predicates are [x < red, x < green, y < blue, y < black]. At (0, -0.14) the
    gripper is on the near side of the blue line (y < -0.125): [F, T, T, T]; one +y step
    (2.5 cm) takes it to y = -0.115, past the blue line: [F, T, F, T]. The authors' rule
    gives DREF the latter, the earlier rule the former.
    """
    from learners.evaluative.feedback_env import FeedbackEnv
    from learners.evaluative.tasks import make_env, scene_graph_fn

    class Recording:
        name = "recording"

        def __init__(self):
            self.seen = []

        def should_query(self, g):
            self.seen.append(np.asarray(g).tolist())
            return False

        def observe(self, g, feedback, predicted):
            pass

        def state_dict(self):
            return {}

        def load_state_dict(self, state):
            pass

    seen = {}
    for after in (True, False):
        env = make_env("reaching-sim", seed=0)
        strategy = Recording()
        wrapper = FeedbackEnv(
            env, "reaching-sim", None, strategy, scene_graph_fn(env), abstract_state_after=after
        )
        wrapper.reset(seed=0)
        wrapper.last_obs = np.asarray(env.unwrapped.place([0.0, -0.14]), dtype=np.float32)
        wrapper.step(np.array([0.0, 1.0], dtype=np.float32))
        seen[after] = strategy.seen[-1]
        env.close()
    assert seen[True] == [False, True, False, True]
    assert seen[False] == [False, True, True, True]


def test_ef_rates_parse_from_the_name_and_ef_match_needs_its_rate():
    from learners.evaluative.config import ConfigError, check_algo, ef_probability

    assert ef_probability("ef-1.6") == pytest.approx(0.016)
    assert ef_probability("ef-100") == 1.0 and ef_probability("ef-match") is None
    for bad in ("ef-0", "ef-101", "ef-x", "dref2"):
        with pytest.raises(ConfigError):
            check_algo(bad)
    ef = make_strategy("ef-8.4", PRESETS["placing-sim"], seed=0)
    assert isinstance(ef, ProbabilisticQuery) and ef.probability == pytest.approx(0.084)
    assert ef.name == "ef-8.4"
    with pytest.raises(ConfigError, match="query_probability"):
        make_strategy("ef-match", PRESETS["placing-sim"], seed=0)
    matched = make_strategy(
        "ef-match", PRESETS["placing-sim"].replace(query_probability=0.123), seed=0
    )
    assert matched.probability == pytest.approx(0.123) and matched.name == "ef-match"


def test_feedback_env_hands_each_kept_moment_to_a_teacher_that_draws_ahead():
    """A teacher with ``moment_recorded`` (the web teacher) gets every snapshot as it is kept,
    the same objects a query's clip then carries."""
    from learners.evaluative.feedback_env import FeedbackEnv
    from learners.evaluative.tasks import make_env, scene_graph_fn
    from learners.teacher import EvaluativeQuery

    class Teacher:
        def __init__(self):
            self.recorded, self.asked = [], []

        def moment_recorded(self, snapshot):
            self.recorded.append(snapshot)

        def evaluate(self, query: EvaluativeQuery) -> int:
            self.asked.append(query)
            return 1

    teacher = Teacher()
    env = make_env("reaching-sim", seed=0)
    wrapper = FeedbackEnv(
        env, "reaching-sim", teacher, make_strategy("ef-100", PRESETS["reaching-sim"], 0),
        scene_graph_fn(env),
        record_snapshots=True,
    )  # fmt: skip
    wrapper.reset(seed=0)
    for _ in range(2):
        wrapper.step(np.zeros(env.action_space.shape, dtype=np.float32))
    assert len(teacher.recorded) == 3  # the episode start, then one per step
    first, second = teacher.asked
    assert [id(s) for s in first.recent_snapshots] == [id(s) for s in teacher.recorded[:2]]
    assert [id(s) for s in second.recent_snapshots] == [id(s) for s in teacher.recorded[1:]]
    state = wrapper.state_dict()
    wrapper.load_state_dict(state)  # a checkpoint load keeps a moment but announces none
    assert len(teacher.recorded) == 3 and len(wrapper.snapshots) == 1
    # plain SAC never asks: its moments are never shown, so none is handed over
    sac = FeedbackEnv(
        env, "reaching-sim", teacher, make_strategy("sac", PRESETS["reaching-sim"], 0),
        scene_graph_fn(env), record_snapshots=True,
    )  # fmt: skip
    sac.reset(seed=0)
    sac.step(np.zeros(env.action_space.shape, dtype=np.float32))
    assert len(teacher.recorded) == 3 and len(sac.snapshots) == 2
    env.close()

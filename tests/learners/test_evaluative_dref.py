"""DREF's query rule (Algorithm 1) against UCB ranks computed by hand."""

import math

import numpy as np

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


def test_ucb_ranks_match_hand_computation():
    c = 0.2
    dref = DrefQuery(rank_threshold=1, ucb_c=c)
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

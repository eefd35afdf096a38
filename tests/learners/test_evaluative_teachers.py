"""The synthetic EF oracle (alpha schedule, sign-safe Eq. 1) and the noisy scripted teacher."""

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC

from learners.evaluative.tasks import make_env
from learners.evaluative.teachers import EFOracle, NoisyTeacher, alpha_schedule
from learners.teacher import BAD, GOOD, NO_FEEDBACK, EvaluativeQuery, Teacher


def _query(state, action, step=0):
    return EvaluativeQuery(step=step, state=state, action=action, abstract_state=np.zeros(3, bool))


class ConstantTeacher:
    """Always gives the same answer."""

    wants_snapshots = False

    def __init__(self, answer: int) -> None:
        self.answer = answer

    def evaluate(self, query):
        return self.answer

    def compare(self, a, b):
        return 0


@pytest.fixture(scope="module")
def oracle():
    th.manual_seed(0)
    model = SAC("MlpPolicy", make_env("lunar-lander"), policy_kwargs={"net_arch": [16, 16]}, seed=0)
    return EFOracle(model)


def test_alpha_schedule_table4():
    assert alpha_schedule(0) == pytest.approx(0.999)
    assert alpha_schedule(100_000) == pytest.approx(1.0)
    assert alpha_schedule(150_000) == pytest.approx(1.0005)
    assert alpha_schedule(20) > alpha_schedule(10)


def test_oracle_is_a_teacher(oracle):
    assert isinstance(oracle, Teacher)


@pytest.mark.parametrize("shift", [-500.0, 500.0])
def test_sign_safe_rule_judges_the_oracles_own_action(oracle, shift):
    """a* itself is good while alpha < 1 and bad once alpha > 1, whatever the sign of Q*."""
    critic_heads = oracle.model.policy.critic.q_networks
    with th.no_grad():
        for head in critic_heads:
            head[-1].bias.fill_(shift)  # push Q* far below / above 0
    state = np.array([0.1, 1.2, 0.0, -0.3, 0.05, 0.0, 0.0, 0.0], dtype=np.float32)
    a_star = oracle.best_action(state)
    q_star = oracle.q_values(state, a_star[None])[0]
    assert np.sign(q_star) == np.sign(shift)
    assert oracle.evaluate(_query(state, a_star, step=0)) == GOOD
    assert oracle.evaluate(_query(state, a_star, step=200_000)) == BAD  # alpha = 1.001


def test_oracle_threshold_matches_formula(oracle):
    rng = np.random.default_rng(1)
    state = np.array([-0.3, 0.8, 0.2, -0.1, -0.1, 0.0, 0.0, 0.0], dtype=np.float32)
    a_star = oracle.best_action(state)
    q_star = oracle.q_values(state, a_star[None])[0]
    for step in (0, 50_000, 150_000):
        alpha = alpha_schedule(step)
        for action in rng.uniform(-1, 1, size=(20, 2)).astype(np.float32):
            q_a = oracle.q_values(state, action[None])[0]
            expected = GOOD if q_a >= q_star - (1 - alpha) * abs(q_star) else BAD
            assert oracle.evaluate(_query(state, action, step)) == expected


def test_noisy_teacher_flips_and_skips_at_its_rates():
    q = _query(np.zeros(8), np.zeros(2))
    assert NoisyTeacher(ConstantTeacher(GOOD), mistake_prob=1.0).evaluate(q) == BAD
    assert NoisyTeacher(ConstantTeacher(GOOD), skip_prob=1.0).evaluate(q) == NO_FEEDBACK
    assert NoisyTeacher(ConstantTeacher(GOOD)).evaluate(q) == GOOD
    noisy = NoisyTeacher(ConstantTeacher(GOOD), mistake_prob=0.2, skip_prob=0.1, seed=5)
    answers = np.array([noisy.evaluate(q) for _ in range(5000)])
    assert 0.08 < np.mean(answers == NO_FEEDBACK) < 0.12
    assert 0.16 < np.mean(answers == BAD) < 0.20  # 0.9 * 0.2
    again = NoisyTeacher(ConstantTeacher(GOOD), mistake_prob=0.2, skip_prob=0.1, seed=5)
    assert [again.evaluate(q) for _ in range(5000)] == answers.tolist()
    assert NoisyTeacher(ConstantTeacher(GOOD), mistake_prob=1.0).compare(None, None) == 1
    with pytest.raises(ValueError, match="mistake_prob"):
        NoisyTeacher(ConstantTeacher(GOOD), mistake_prob=1.5)

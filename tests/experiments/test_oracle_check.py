"""oracle-check's Monte-Carlo truth on a tiny sample: real Reaching-Sim (authors' rules), a
judge whose labels are known (the exact teacher), and one that approves everything."""

from __future__ import annotations

import numpy as np
import pytest

from experiments.evaluative.oracle_check import LabelledStep, rule_label, score
from learners.evaluative.exact import ExactReachingTeacher
from learners.evaluative.tasks import make_env
from learners.teacher import BAD, GOOD, EvaluativeQuery
from sim.reaching import AUTHORS_REACHING_LAYOUT, AUTHORS_STEP_SIZE

L = AUTHORS_REACHING_LAYOUT


def greedy(obs: np.ndarray) -> np.ndarray:
    """Full steps toward a point 4 mm inside the target area: an optimal policy."""
    goal = np.clip(obs, [L.red_x + 0.004, L.blue_y + 0.004], [L.green_x - 0.004, L.black_y - 0.004])
    return np.clip((goal - obs) / AUTHORS_STEP_SIZE, -1.0, 1.0)


def test_rule_label_by_hand():
    assert rule_label(0.99, 0.99, 0, "authors") == GOOD
    assert rule_label(0.99**2, 0.99, 0, "authors") == BAD
    # raw Eq. 1 with Q* < 0 is stricter: a* itself fails, only a better action passes
    assert rule_label(-1.0, -1.0, 0, "authors") == BAD
    assert rule_label(-0.9985, -1.0, 0, "authors") == GOOD
    assert rule_label(-1.0005, -1.0, 0, "sign-safe") == GOOD  # within 0.1 % of |Q*|


@pytest.fixture(scope="module")
def sample():
    env = make_env("reaching-sim", rules="authors")
    exact = ExactReachingTeacher.for_rules("authors")
    records = []
    for i, (x, y) in enumerate([(-0.14, 0.0), (-0.11, 0.05), (0.12, 0.2), (0.0, -0.24)]):
        env.reset(seed=i)
        s = env.place([x, y])
        snap = env.snapshot()
        for a in (greedy(s), -greedy(s), np.array([0.3, 0.0])):
            label = exact.evaluate(EvaluativeQuery(5, s, a, np.zeros(4, dtype=bool)))
            records.append(LabelledStep(5, s, a, label, greedy(s), snap))
    yield env, records
    env.close()


def test_exact_labels_agree_with_the_monte_carlo_truth(sample):
    env, records = sample
    result = score(records, env, greedy, rule="authors", cap=60)
    assert result["n"] == 12
    assert result["accuracy"] == 1.0
    assert result["rollouts_capped"] == 0
    truth_bad = sum(r.label == BAD for r in records)
    assert 0 < truth_bad < 12 and result["truth_bad"] == truth_bad
    assert result["p_good_given_truth_bad"] == 0.0


def test_approving_everything_scores_the_truths_share_of_good(sample):
    env, records = sample
    approving = [
        LabelledStep(r.step, r.state, r.action, GOOD, r.a_star, r.snapshot) for r in records
    ]
    result = score(approving, env, greedy, rule="authors", cap=60)
    good = sum(r.label == GOOD for r in records)
    assert result["accuracy"] == pytest.approx(good / 12)
    assert result["p_good_given_truth_bad"] == 1.0
    assert result["p_good_oracle"] == 1.0

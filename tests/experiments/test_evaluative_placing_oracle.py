"""The shipped Placing-Sim oracle: it loads as the EF teacher, solves episodes, judges sensibly.

Real Placing-Sim (robosuite/MuJoCo) and the repository's shipped SB3 zip; nothing is faked.
"""

from __future__ import annotations

import json

import numpy as np

from experiments.evaluative.oracle_training import evaluate_oracle
from learners.evaluative.tasks import make_env
from learners.evaluative.teachers import EFOracle, oracle_path
from learners.teacher import BAD, GOOD, EvaluativeQuery


def _query(state: np.ndarray, action: np.ndarray) -> EvaluativeQuery:
    return EvaluativeQuery(step=0, state=state, action=action, abstract_state=np.zeros(6, bool))


def test_shipped_placing_oracle_loads_and_its_policy_drops_the_ball_through_the_hoop() -> None:
    provenance = json.loads(oracle_path("placing-sim").with_suffix(".json").read_text())
    assert provenance["task"] == "placing-sim" and provenance["measured"]["success_rate"] >= 0.8
    oracle = EFOracle.for_task("placing-sim")
    result = evaluate_oracle(oracle.model, "placing-sim", episodes=2, seed=100_003)
    assert result["success_rate"] == 1.0 and result["mean_return"] == 1.0


def test_shipped_placing_oracle_calls_an_early_release_bad_and_its_own_action_good() -> None:
    oracle = EFOracle.for_task("placing-sim")
    env = make_env("placing-sim")
    state, _ = env.reset(seed=11)  # 25 cm short of the hoop: dropping here misses
    own = oracle.best_action(state)
    release = own.copy()
    release[3] = -1.0
    assert own[3] > 0.0  # it carries the ball on
    assert oracle.evaluate(_query(state, own)) == GOOD
    assert oracle.evaluate(_query(state, release)) == BAD
    q_own, q_release = oracle.q_values(state, np.stack([own, release]))
    assert q_own > q_release + 5.0  # the -1 x reward_scale of a miss shows in Q*
    env.close()

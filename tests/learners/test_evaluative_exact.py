"""The exact Reaching teacher: the optimal Q of the point-mass model on hand-computed states."""

from __future__ import annotations

import numpy as np
import pytest

from learners.evaluative.exact import ExactReachingTeacher
from learners.teacher import BAD, GOOD, EvaluativeQuery

G = 0.99


def ask(teacher: ExactReachingTeacher, state, action, step: int = 10) -> int:
    s, a = np.array(state, dtype=np.float64), np.array(action, dtype=np.float64)
    return teacher.evaluate(EvaluativeQuery(step, s, a, np.zeros(4, dtype=bool)))


@pytest.fixture()
def teacher():
    return ExactReachingTeacher(gamma=G)


def test_steps_to_go_by_hand(teacher):
    assert teacher.steps_to_go(np.array([-0.10, 0.0])) == 2  # 5 cm left of the red line
    assert teacher.steps_to_go(np.array([-0.11, 0.0])) == 3  # 6 cm: 2.4 steps
    assert teacher.steps_to_go(np.array([0.0, -0.30])) == 7  # 17.5 cm in front: 7 steps
    assert teacher.steps_to_go(np.array([0.12, 0.20])) == 3  # dx 7 cm, dy 7.5 cm: max 3
    assert teacher.steps_to_go(np.array([0.0, 0.0])) == 0


def test_optimal_q_by_hand(teacher):
    s = [-0.10, 0.0]
    assert teacher.best_q(np.array(s)) == pytest.approx(G**1)
    assert teacher.q_value(np.array(s), np.array([1.0, 0.0])) == pytest.approx(G**1)  # -> 1 left
    assert teacher.q_value(np.array(s), np.array([0.5, 0.0])) == pytest.approx(G**2)
    assert teacher.q_value(np.array(s), np.array([-1.0, 0.0])) == pytest.approx(G**3)
    # entering the target pays R at once
    assert teacher.q_value(np.array([-0.06, 0.0]), np.array([1.0, 0.0])) == pytest.approx(1.0)


def test_labels_by_hand(teacher):
    s = [-0.10, 0.0]
    assert ask(teacher, s, [1.0, 0.0]) == GOOD
    assert ask(teacher, s, [1.0, 0.9]) == GOOD  # y has slack inside the target's span
    assert ask(teacher, s, [0.5, 0.0]) == BAD  # one step more: gamma < alpha
    assert ask(teacher, s, [-1.0, 0.0]) == BAD


def test_an_action_the_boundary_rejects_stays_put(teacher):
    s = np.array([-0.195, 0.0])  # 5 mm inside P's edge at x = -0.20
    assert teacher.next_state(s, np.array([-1.0, 0.0])) == pytest.approx(s)
    assert ask(teacher, s, [-1.0, 0.0]) == BAD
    assert ask(teacher, s, [1.0, 0.0]) == GOOD


def test_authors_geometry_by_hand():
    """The authors' rules: 1 cm per decision, P widened to x >= -0.30."""
    teacher = ExactReachingTeacher.for_rules("authors", gamma=G)
    assert teacher.steps_to_go(np.array([-0.229, 0.001])) == 18  # their start: 17.9 cm
    assert teacher.steps_to_go(np.array([-0.10, 0.0])) == 5
    # -0.295 - 1 cm leaves P: the action is ignored and the arm stays
    assert teacher.q_value(np.array([-0.295, 0.0]), np.array([-1.0, 0.0])) == pytest.approx(G**25)
    assert teacher.best_q(np.array([-0.295, 0.0])) == pytest.approx(G**24)
    assert ask(teacher, [-0.295, 0.0], [1.0, 0.3]) == GOOD
    assert ask(teacher, [-0.295, 0.0], [0.4, 0.0]) == BAD  # 24.1 steps left: 25

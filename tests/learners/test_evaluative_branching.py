"""Look-ahead branches: a trial whose answers are learned ahead asks what the plain learner asks.

Real Reaching-Sim learners (training from step 5, 2 gradient steps a step: small and
quick, but every answer changes what follows). The plain learner is trained with a
scripted teacher of mixed answers (U, T, Y). The same learner, seed and answers are run
through :func:`learn_with_branches`: at every query, branches for all three answers run
on spare learners up to their next query, and the branch of the answer given becomes
the learner. Checked: the queries (step, state and action, bit for bit), the networks at
the end, the counts and the step log are the plain learner's, and every answer once the
learner trains was taken by a branch (none by the live learner).
"""

from __future__ import annotations

import pytest
import torch as th

from learners.evaluative.branching import Branches, Relay, learn_with_branches
from learners.evaluative.config import PRESETS
from learners.evaluative.learner import build_learner

TASK, BUDGET, SCRIPT = "reaching-sim", 40, [1, -1, 0, 1, 1, -1, 0, 0]


def _config():  # noqa: ANN202
    return PRESETS[TASK].replace(
        total_steps=BUDGET, learning_starts=5, gradient_steps=2, buffer_size=1000
    )


class _Scripted:
    wants_snapshots = True

    def __init__(self) -> None:
        self.asked: list[tuple[int, bytes, bytes]] = []

    def answer(self, query) -> int:  # noqa: ANN001
        self.asked.append((query.step, query.state.tobytes(), query.action.tobytes()))
        return SCRIPT[(len(self.asked) - 1) % len(SCRIPT)]

    evaluate = answer


def _steps(learner) -> list[tuple]:  # noqa: ANN001
    return [(r["step"], r["action"].tobytes(), r["answer"]) for r in learner.rows]


@pytest.mark.parametrize("algo", ["ef-50", "dref"])
def test_branches_ask_what_the_plain_learner_asks(algo: str) -> None:
    plain_teacher = _Scripted()
    plain = build_learner(TASK, algo, plain_teacher, _config(), seed=3)
    plain.rows = []
    plain.env.on_transition = lambda **row: plain.rows.append(row)
    plain.learn(BUDGET)

    teacher = _Scripted()
    learner = build_learner(TASK, algo, teacher, _config(), seed=3)
    learner.rows = []
    rows = learner.rows
    learner.env.on_transition = lambda **row: rows.append(row)
    branches = Branches(lambda: build_learner(TASK, algo, Relay(), _config(), seed=3), BUDGET)

    def ask(query) -> int:  # noqa: ANN001
        for answer in branches.order():  # each answer's branch, to its next query
            if not branches.start(answer) and branches.spare_needed():
                branches.make_spare()
                branches.start(answer)
            while branches.step(answer):
                pass
        return teacher.answer(query)

    def adopt(branch) -> None:  # noqa: ANN001
        rows.extend(branch.transitions)
        branch.learner.env.on_transition = lambda **row: rows.append(row)

    end = learn_with_branches(learner, branches, ask, lambda record: None, on_adopt=adopt)

    assert len(teacher.asked) >= 10
    assert teacher.asked == plain_teacher.asked
    # every answer had its next steps run ahead, before the learner trains and after
    training = [q for q in teacher.asked if q[0] > _config().learning_starts]
    assert len(training) >= 8 and branches.adopted == len(teacher.asked)
    assert end.num_timesteps == BUDGET
    for mine, theirs in zip(
        end.model.policy.parameters(), plain.model.policy.parameters(), strict=True
    ):
        assert th.equal(mine, theirs)
    assert end.stats() == plain.stats()
    end.rows = rows
    assert _steps(end) == _steps(plain)

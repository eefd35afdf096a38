"""The exact synthetic human of Reaching-Sim: appendix Eq. 1 on the task's optimal Q.

A positive control for the trained oracles (``EFOracle``): it needs no critic, so a learner
that does badly with it does badly for reasons of its own.

The optimal Q of Reaching-Sim follows from the point-mass model of the arm
(``sim.reaching.steps_to_go``): a success pays R and ends the episode, every other step
pays 0, so with n(x) the fewest decisions from x into the target area,

    Q*(s, a) = R * gamma ** n(s'),   s' = s + step_size * a   (s' = s if P rejects it),

and V*(s) = R * gamma ** (n(s) - 1) for s outside the target. The horizon is left out, as
SAC bootstraps through it. R cancels out of the rule, so Q is computed with R = 1.

The rule is Eq. 1 with a* an optimal action: +1 when Q*(s, a) >= alpha * Q*(s, a*), else
-1. Q* > 0 everywhere, so the sign-safe and the authors' forms agree; with
alpha = 0.999 + 1e-8 T > gamma = 0.99, an action is approved exactly when it makes the
fewest-decisions progress: n(s') <= n(s) - 1.
"""

from __future__ import annotations

import numpy as np

from learners.evaluative.teachers import alpha_schedule
from learners.teacher import BAD, GOOD, BuiltInTeacher, EvaluativeQuery, Segment, TeacherError


class ExactReachingTeacher(BuiltInTeacher):
    """Evaluative feedback from Reaching-Sim's optimal Q (the module doc gives the model).

    gamma: the discount of Q* (the learners' 0.99).
    step_size / layout: the task's (``sim.reaching``'s under the appendix rules by default;
        :meth:`for_rules` gives each rules' own).
    """

    wants_snapshots = False

    def __init__(self, gamma: float = 0.99, step_size: float | None = None, layout=None) -> None:
        from sim.reaching import REACHING_LAYOUT, STEP_SIZE

        self.gamma = float(gamma)
        self.step_size = float(step_size if step_size is not None else STEP_SIZE)
        self.layout = layout if layout is not None else REACHING_LAYOUT

    @classmethod
    def for_rules(cls, rules: str, gamma: float = 0.99) -> ExactReachingTeacher:
        """The exact teacher of Reaching-Sim on ``rules`` (their step and boundary P)."""
        from sim.reaching import reaching_geometry

        layout, step_size = reaching_geometry(rules)
        return cls(gamma=gamma, step_size=step_size, layout=layout)

    def next_state(self, state: np.ndarray, action: np.ndarray) -> np.ndarray:
        """s': the commanded move from s, or s itself where the boundary P rejects it."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[:2], -1.0, 1.0)
        candidate = np.asarray(state, dtype=np.float64)[:2] + a * self.step_size
        return candidate if self.layout.in_workspace(candidate) else np.asarray(state)[:2]

    def steps_to_go(self, xy: np.ndarray) -> int:
        from sim.reaching import steps_to_go

        return steps_to_go(xy, self.layout, self.step_size)

    def q_value(self, state: np.ndarray, action: np.ndarray) -> float:
        """Q*(s, a) with R = 1."""
        return float(self.gamma ** self.steps_to_go(self.next_state(state, action)))

    def best_q(self, state: np.ndarray) -> float:
        """Q*(s, a*) = V*(s) with R = 1 (1 inside the target area)."""
        return float(self.gamma ** max(self.steps_to_go(state) - 1, 0))

    def evaluate(self, query: EvaluativeQuery) -> int:
        """+1 when the action's Q* is within Eq. 1's alpha of the optimal action's."""
        alpha = alpha_schedule(query.step)
        q_a = self.q_value(query.state, query.action)
        return GOOD if q_a >= alpha * self.best_q(query.state) else BAD

    def compare(self, a: Segment, b: Segment) -> int:
        """Not answered: this teacher judges single actions."""
        raise TeacherError("ExactReachingTeacher answers evaluative queries only")

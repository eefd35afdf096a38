"""Synthetic preference teachers behind :class:`learners.teacher.Teacher`.

- :class:`PreferenceOracle`: the appendix's synthetic human: q = 0 if r(xi) > r(xi') else 1,
  r = theta^T Phi (Eq. 2).
- :class:`ScriptedPreferenceTeacher`: a noisy scripted teacher as in B-Pref (Lee et al.
  2021), for robustness runs: rationality beta (softmax on returns; inf = the oracle),
  myopia gamma (step t of T weighted gamma^(T-1-t): recent steps count more), mistake eps
  (the answer is flipped), skip (neither segment's return reaches the threshold) and
  equal (returns closer than the threshold). The teacher interface answers 0 or 1 only,
  so "equal" answers with a fair coin (a forced choice) and "skip" raises
  :class:`QuerySkipped`, which the learner counts against its budget without data.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from learners.preference.features import FeatureSpec
from learners.preference.numerics import dot, strictly_greater
from learners.teacher import BuiltInTeacher, EvaluativeQuery, Segment, TeacherError


class QuerySkipped(TeacherError):
    """The teacher declined to compare these two segments (B-Pref's skip)."""


class PreferenceOracle(BuiltInTeacher):
    """The synthetic human of appendix section 3, who knows the true theta.

    theta: the true reward weights (in the task's feature order).
    """

    def __init__(self, theta: np.ndarray) -> None:
        self.theta = np.asarray(theta, dtype=float)

    def compare(self, a: Segment, b: Segment) -> int:
        """0 if theta^T Phi(a) > theta^T Phi(b), else 1 (a tie in exact arithmetic: 1)."""
        ra, rb = float(dot(self.theta, a.features)), float(dot(self.theta, b.features))
        scale = float(dot(np.abs(self.theta), np.abs(a.features) + np.abs(b.features)))
        return 0 if strictly_greater(ra, rb, scale) else 1

    def evaluate(self, query: EvaluativeQuery) -> int:
        raise TeacherError("the preference oracle answers compare() only, not evaluate()")


class ScriptedPreferenceTeacher(BuiltInTeacher):
    """A B-Pref style noisy preference teacher.

    theta: true reward weights.
    beta: rationality; P(a) = softmax(beta * r) over the two returns; inf = deterministic.
    gamma: myopia discount over a segment's steps (1 = not myopic); needs ``spec``.
    eps_mistake: probability of flipping the answer.
    skip_threshold: skip when both returns are below it (None = never skip).
    equal_threshold: a fair coin when |r(a) - r(b)| is below it (None = never).
    spec, scene_graph_names: to recompute per-step features for myopia.
    seed: the teacher's own randomness.
    """

    def __init__(
        self,
        theta: np.ndarray,
        beta: float = float("inf"),
        gamma: float = 1.0,
        eps_mistake: float = 0.0,
        skip_threshold: float | None = None,
        equal_threshold: float | None = None,
        spec: FeatureSpec | None = None,
        scene_graph_names: Sequence[str] | None = None,
        seed: int = 0,
    ) -> None:
        if gamma < 1.0 and (spec is None or scene_graph_names is None):
            raise ValueError("a myopic teacher (gamma < 1) needs spec and scene_graph_names")
        self.theta = np.asarray(theta, dtype=float)
        self.beta, self.gamma, self.eps_mistake = beta, gamma, eps_mistake
        self.skip_threshold, self.equal_threshold = skip_threshold, equal_threshold
        self.spec, self.names = spec, scene_graph_names
        self.rng = np.random.default_rng(seed)

    def segment_return(self, seg: Segment) -> float:
        """The teacher's (possibly myopic) return of a segment."""
        if self.gamma >= 1.0:
            return float(dot(self.theta, seg.features))
        phi = self.spec.phi(seg.abstract_states, seg.states, seg.actions, self.names)
        w = self.gamma ** np.arange(len(phi) - 1, -1, -1)
        return float(w @ (phi @ self.theta))

    def compare(self, a: Segment, b: Segment) -> int:
        """0 if the first segment is better, 1 otherwise, with B-Pref's noise."""
        ra, rb = self.segment_return(a), self.segment_return(b)
        if self.skip_threshold is not None and max(ra, rb) < self.skip_threshold:
            raise QuerySkipped("neither segment shows anything worth comparing")
        if self.equal_threshold is not None and abs(ra - rb) < self.equal_threshold:
            answer = int(self.rng.random() < 0.5)
        elif np.isinf(self.beta):
            answer = 0 if ra > rb else 1
        else:
            p_first = 1.0 / (1.0 + np.exp(-self.beta * (ra - rb)))
            answer = 0 if self.rng.random() < p_first else 1
        if self.rng.random() < self.eps_mistake:
            answer = 1 - answer
        return answer

    def evaluate(self, query: EvaluativeQuery) -> int:
        raise TeacherError("the scripted preference teacher answers compare() only")

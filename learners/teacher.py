"""The teacher interface: the one way a learner asks a person (or an oracle) for guidance.

Every learner calls a :class:`Teacher`; the synthetic oracles, the noisy scripted teachers
and the study server's web teacher are interchangeable implementations of it, so the
same learner code runs a simulation and a human study.

Conventions (appendix sections 2 and 3):

- ``evaluate(query)`` returns ``+1`` (good, the U key), ``-1`` (bad, the T key) or ``0``
  (no feedback / the query makes no sense, the Y key).
- ``compare(a, b)`` returns ``0`` when the first segment is better (the 1 key) and ``1``
  when the second is better (the 2 key).

A teacher may block (the web teacher waits until the participant's answer is committed).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

GOOD, BAD, NO_FEEDBACK = 1, -1, 0
FIRST_BETTER, SECOND_BETTER = 0, 1


@dataclass
class EvaluativeQuery:
    """What the learner just did, sent to a teacher for good / bad feedback.

    step: the learner's global environment step of the queried action.
    state: the low-level state s the action was taken in.
    action: the action a taken (in the environment's action space).
    abstract_state: the scene-graph vector g of s (booleans).
    recent_snapshots: the environment snapshots (``env.snapshot()``) of the steps since
        the previous query, oldest first, ending with the queried step: what a person
        needs to see as a clip. Synthetic teachers ignore it.
    info: anything else a teacher may show or log (episode, reward so far...).
    """

    step: int
    state: np.ndarray
    action: np.ndarray
    abstract_state: np.ndarray
    recent_snapshots: list[Any] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)


@dataclass
class Segment:
    """A trajectory or a fragment of one, as compared in a preference query.

    states, actions: low-level arrays, one row per step.
    features: Phi(xi), the summed feature vector of the segment (appendix Eq. 2).
    abstract_states: the scene-graph vector of each step (booleans), optional.
    snapshots: environment snapshots of each step, for rendering the clip; optional.
    meta: where it came from (pool trajectory index, start, end...).
    """

    states: np.ndarray
    actions: np.ndarray
    features: np.ndarray
    abstract_states: np.ndarray | None = None
    snapshots: list[Any] | None = None
    meta: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class Teacher(Protocol):
    """Gives guidance when a learner asks for it."""

    def evaluate(self, query: EvaluativeQuery) -> int:
        """Feedback on the queried action: +1 good, -1 bad, 0 no feedback."""
        ...

    def compare(self, a: Segment, b: Segment) -> int:
        """Which segment is better: 0 the first, 1 the second."""
        ...


class TeacherError(RuntimeError):
    """A teacher could not answer (withdrawn participant, server shutting down...)."""

"""The teacher interface: the one way a learner asks a person (or an oracle) for guidance.

Every learner calls a :class:`Teacher`; the synthetic oracles, the noisy scripted teachers
and the study server's web teacher are interchangeable implementations of it, so the
same learner code runs a simulation and a human study.

The seam is ``ask(query) -> answer``. Each guidance type brings its query type, which says
which type it is (``kind``), what it shows (``clips``: snapshot sequences) and which
answers it allows (``answers``), as APReL keeps a query type beside its response type
(:class:`GuidanceQuery`). The two built-in types (appendix sections 2 and 3):

- :class:`EvaluativeQuery`: ``+1`` (good, the U key), ``-1`` (bad, the T key) or ``0``
  (no feedback / the query makes no sense, the Y key);
- :class:`PreferenceQuery` of two :class:`Segment` s: ``0`` when the first is better (the
  1 key), ``1`` when the second is (the 2 key).

``evaluate(query)`` and ``compare(a, b)`` are those two types' conveniences, the same as
``ask(query)`` and ``ask(PreferenceQuery(a, b))``, which the built-in learners call: the
synthetic teachers implement them and get ``ask`` from :class:`BuiltInTeacher`; a teacher
that implements only ``ask`` (the web teacher) gets them from :class:`AskingTeacher`.

A teacher may block (the web teacher waits until the participant's answer is committed).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from learners import catalog

GOOD, BAD, NO_FEEDBACK = 1, -1, 0
FIRST_BETTER, SECOND_BETTER = 0, 1


@runtime_checkable
class GuidanceQuery(Protocol):
    """What every query a learner asks says about itself (one dataclass per guidance type).

    kind: the guidance type's name (``learners.catalog.GUIDANCE_TYPES``).
    answers: the answers the learner accepts; a teacher returns one of them.
    clips: what a person is shown, one snapshot sequence (``env.snapshot()``) per clip.
    step: the learner's step the query belongs to (0 where it has none).
    abstract_state: the scene-graph vector the query is about, or None.
    stops_at_step: the robot stopped at ``step`` to ask (a study page's progress moves there).
    """

    kind: ClassVar[str]
    answers: ClassVar[tuple[int, ...]]
    stops_at_step: ClassVar[bool]

    @property
    def clips(self) -> Sequence[Sequence[Any]]: ...

    @property
    def step(self) -> int: ...

    @property
    def abstract_state(self) -> Any: ...

    def record(self) -> dict[str, Any]:
        """What a teacher keeps with the query besides its clips (JSON-able values)."""
        ...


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

    kind: ClassVar[str] = catalog.EVALUATIVE
    answers: ClassVar[tuple[int, ...]] = (GOOD, BAD, NO_FEEDBACK)
    stops_at_step: ClassVar[bool] = True

    @property
    def clips(self) -> list[list[Any]]:
        """One clip: the steps since the previous query."""
        return [self.recent_snapshots]

    def record(self) -> dict[str, Any]:
        """``info``."""
        return dict(self.info)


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


@dataclass
class PreferenceQuery:
    """Two segments to compare: which one is better (``FIRST_BETTER`` / ``SECOND_BETTER``)."""

    a: Segment
    b: Segment

    kind: ClassVar[str] = catalog.PREFERENCE
    answers: ClassVar[tuple[int, ...]] = (FIRST_BETTER, SECOND_BETTER)
    stops_at_step: ClassVar[bool] = False
    abstract_state: ClassVar[None] = None

    @property
    def clips(self) -> list[list[Any]]:
        """Both segments' snapshots, the first segment's first."""
        return [list(self.a.snapshots or []), list(self.b.snapshots or [])]

    @property
    def step(self) -> int:
        """The first segment's ``meta["step"]`` (0 without one)."""
        return int(self.a.meta.get("step", 0)) if isinstance(self.a.meta, dict) else 0

    def record(self) -> dict[str, Any]:
        """Both segments' ``meta`` (``a``, ``b``) and feature sums (``features_a``, ``_b``)."""
        return {
            "a": self.a.meta,
            "b": self.b.meta,
            "features_a": np.asarray(self.a.features, dtype=float).tolist(),
            "features_b": np.asarray(self.b.features, dtype=float).tolist(),
        }


@runtime_checkable
class Teacher(Protocol):
    """Gives guidance when a learner asks for it: ``ask`` any guidance type's query;
    ``evaluate`` and ``compare`` are the built-in types' conveniences."""

    def ask(self, query: GuidanceQuery) -> int:
        """The answer to ``query``: one of ``query.answers``."""
        ...

    def evaluate(self, query: EvaluativeQuery) -> int:
        """Feedback on the queried action: +1 good, -1 bad, 0 no feedback."""
        ...

    def compare(self, a: Segment, b: Segment) -> int:
        """Which segment is better: 0 the first, 1 the second."""
        ...


class TeacherError(RuntimeError):
    """A teacher could not answer (withdrawn participant, server shutting down...)."""


class BuiltInTeacher:
    """A teacher of the built-in types, answering in ``evaluate`` / ``compare`` (the
    synthetic oracles and scripted teachers): ``ask`` hands each query there, and refuses
    (TeacherError) a type it has no method for."""

    def ask(self, query: GuidanceQuery) -> int:
        """The answer of ``evaluate`` or ``compare`` to an evaluative or preference query."""
        if isinstance(query, EvaluativeQuery):
            return self.evaluate(query)
        if isinstance(query, PreferenceQuery):
            return self.compare(query.a, query.b)
        raise TeacherError(f"{type(self).__name__} cannot answer a {query.kind} query")

    def evaluate(self, query: EvaluativeQuery) -> int:
        """Feedback on the queried action (each subclass's own)."""
        raise NotImplementedError

    def compare(self, a: Segment, b: Segment) -> int:
        """Which segment is better (each subclass's own)."""
        raise NotImplementedError


class AskingTeacher:
    """A teacher that answers every query in ``ask``; the built-in types' conveniences
    (``evaluate``, ``compare``) ask through it."""

    def ask(self, query: GuidanceQuery) -> int:
        """The answer to ``query`` (each subclass's own)."""
        raise NotImplementedError

    def evaluate(self, query: EvaluativeQuery) -> int:
        """``ask(query)``: +1 good, -1 bad, 0 no feedback."""
        return self.ask(query)

    def compare(self, a: Segment, b: Segment) -> int:
        """``ask(PreferenceQuery(a, b))``: 0 the first is better, 1 the second."""
        return self.ask(PreferenceQuery(a, b))

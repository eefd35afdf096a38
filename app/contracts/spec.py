"""The trial-learner contracts: what a worker runs, what it reports, what it may offer.

One place for the types the worker, the learner factories (the real one in
:mod:`app.workers.learners`, a test's scripted one) and the guidance types share; it
imports no learner and no factory, so nothing imports back into it. A factory module is
found by name in :mod:`app.workers.factory`.

Capabilities beyond ``run`` are typed protocols a trial learner may implement, checked
with ``isinstance`` (never attribute digging):

- :class:`OffersLookAhead`: its learner can prepare the next query for each possible
  answer while the person watches (:mod:`app.workers.look_ahead`);
- :class:`OffersMoments`: it has recorded moments (snapshots) worth drawing ahead in
  idle time (:mod:`app.workers.render_ahead`).

Catch queries (known-answer queries, :mod:`app.workers.catch`): a factory may offer
``catch_source(spec, trial_learner)``, a :class:`CatchSource`; the guidance type turns
what it gives into a :class:`CatchQuery`.
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from learners.teacher import Segment, Teacher


@dataclass(frozen=True)
class TrialSpec:
    """One trial to train: task, guidance type, algorithm, budget, parameters and seed.

    budget: environment steps (evaluative) or queries (preference).
    checkpoint_dir: a folder the learner may write checkpoints into.
    params: the condition's parameters, typed and complete (``learners.catalog``:
        k, c, lambda for DREF; p, lambda for EF; DRPL's queries_per_dimension and
        fragment_length), by their catalog names.
    eval_episodes: episodes of the final policy evaluation (evaluative trials).
    pool_size: trajectories in a preference trial's pool (0: the Table 5 preset, 120).
    pool_cache_dir: where preference pools are cached (None: the learners' default).
    """

    task: str
    guidance: str
    algo: str
    budget: int
    seed: int
    checkpoint_dir: Path
    params: Mapping[str, int | float] = field(default_factory=dict)
    eval_episodes: int = 2
    pool_size: int = 0
    pool_cache_dir: Path | None = None


@dataclass
class TrialResult:
    """Metrics of a finished trial (None where the guidance type has no such metric).

    evaluate: the final policy evaluation, run by the worker *after* the trial is stored as
    done, so the participant moves on meanwhile (it returns ``(final_return,
    final_success)``, which are then written to the trial's row); None: the metrics above
    are final already.
    """

    final_return: float | None = None
    final_success: float | None = None
    theta: list[float] | None = None
    feature_names: list[str] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    evaluate: Callable[[], tuple[float | None, float | None]] | None = None


Progress = Callable[[dict[str, Any]], None]


class TrialLearner(Protocol):
    """A learner as a worker runs it: train within the budget, asking its teacher."""

    def run(self, progress: Progress) -> TrialResult:
        """Train to the end of the budget and report the trial's metrics."""
        ...


class ClipRenderer(Protocol):
    """Turns what a learner sends (environment snapshots) into video frames."""

    fps: float

    def frames(self, snapshots: list[Any]) -> list[np.ndarray]:
        """RGB frames (H x W x 3, uint8), one per snapshot."""
        ...


class LearnerFactory(Protocol):
    """A module that builds trial learners and clip renderers (the real one or a test's)."""

    def build(self, spec: TrialSpec, teacher: Teacher) -> TrialLearner: ...

    def renderer(self, spec: TrialSpec) -> ClipRenderer: ...


class LookAheadBranch(Protocol):
    """One possible answer's outcome: the query that would follow it (None: budget spent)."""

    next_segments: Sequence[Segment] | None


@runtime_checkable
class LookAheadLearner(Protocol):
    """A learner that can learn a possible answer ahead, while its query is being asked."""

    def pending_index(self) -> int | None:
        """The index of the query being asked now (None when none is)."""
        ...

    def first_preferred_probability(self) -> float | None:
        """P(answer 0) to the pending query under the learner's current belief."""
        ...

    def look_ahead_pieces(self, answer: int) -> Generator[None, None, LookAheadBranch | None]:
        """Learn ``answer`` on a copy and choose the next query (adopted if it comes): a
        generator that pauses every few milliseconds; its value is the branch."""
        ...

    def look_ahead_both_pieces(
        self, answered: Callable[[], int | None] | None = None
    ) -> Generator[None, None, Mapping[int, LookAheadBranch]]:
        """Both answers' branches (as ``look_ahead_pieces``), computed together: a generator
        whose value maps each answer to its branch; once ``answered()`` tells the answer,
        only that one's branch is finished."""
        ...


@runtime_checkable
class OffersLookAhead(Protocol):
    """A trial learner whose learner supports look-ahead."""

    def look_ahead_learner(self) -> LookAheadLearner:
        """The learner to prepare queries with."""
        ...


@runtime_checkable
class OffersBranches(Protocol):
    """A trial learner whose next steps can be run ahead for each answer (evaluative)."""

    def look_ahead_branches(self, moments: Callable[[Any], None] | None) -> Any:
        """Its :class:`learners.evaluative.branching.Branches` (its run then adopts them), or
        None where it cannot branch; ``moments``: called with each moment a branch records."""
        ...


@runtime_checkable
class OffersMoments(Protocol):
    """A trial learner with recorded moments a renderer may draw ahead of being asked."""

    def moments(self) -> Iterable[Any]:
        """The snapshots, most useful first (e.g. a preference pool's trajectories)."""
        ...


@dataclass(frozen=True)
class CatchQuery:
    """A known-answer query: its clips (snapshots per clip), the answer it expects.

    expected: the answer a person who watches gives (the teacher's convention: +1 / -1
    for evaluative, 0 / 1 for preference); info: stored with the query (for a scripted
    participant, the features the page shows). abstract_state: what the page shows of a
    query of its kind (evaluative: the scene-graph vector g of the clip's last step, as a
    learner's query carries; preference: None, as theirs), so that nothing the page
    receives tells a catch query from the learner's own.
    """

    clips: list[list[Any]]
    expected: int
    info: dict[str, Any]
    step: int = 0
    abstract_state: list[int] | None = None


@dataclass(frozen=True)
class CatchClip:
    """A scripted clip for an evaluative catch query.

    snapshots: the clip's moments, oldest first; abstract_state: the scene-graph vector g
    of its last step (g = scene_graph(s_{t+1}, a_t), the rule of the learners' queries).
    """

    snapshots: list[Any]
    abstract_state: np.ndarray


class CatchSource(Protocol):
    """Material for catch queries from a trial's task (its scripted controller, its pool)."""

    def scripted_clip(self, success: bool, rng: np.random.Generator) -> CatchClip:
        """The task's scripted controller reaching its goal (success) or driving away from
        it (an obvious failure), with the abstract state where the clip ends."""
        ...

    def clear_pair(self, rng: np.random.Generator) -> tuple[Segment, Segment]:
        """Two segments, the first clearly better than the second under the true reward,
        each of the kind the trial's learner compares (its fragments' lengths)."""
        ...

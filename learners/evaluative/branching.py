"""An evaluative learner's next steps, run ahead for each possible answer (look-ahead branches).

While a person watches the clip of query t, the learner could already take its next
steps, up to its next query, for each answer it may get (U, T, Y). :class:`Branches`
does that on spare copies of the learner, and when the answer comes, the copy that
learned that answer becomes the learner (:meth:`Branches.adopt`): its next query is
already asked, and what it did is exactly what the learner would have done.

How a learner is paused and copied, in one thread:

- every learner's :meth:`~EvaluativeLearner.learn` runs in its own greenlet
  (:class:`LearnerRun`). Its teacher is a :class:`Relay`, which hands each query to the
  greenlet that drives it and waits there for the answer; a branch hands control back
  after every step and every gradient step, so branches advance in pieces of a few
  milliseconds between the web teacher's answer checks. One thread keeps the GL context of the clip renderer
  where it was made, and no lock is shared with anything;
- the learner keeps its state before every step (``keep_step_starts``). A branch for
  query t is a spare learner loaded from that state and the live learner's replay
  buffer (:meth:`~EvaluativeLearner.restore_step`), which runs step t again: its action,
  its env step and the same query, which the branch answers itself with its answer;
- the global random generators (torch, NumPy, Python) are each run's own: a run's are
  put in place when it is switched to and kept when it hands control back, so a branch
  draws exactly the numbers the learner would have drawn and the live learner's own
  stream is not touched by it.

``tests/learners/test_evaluative_branching.py`` checks that a trial run with branches
adopted asks the same queries (steps, states, actions) and ends with the same networks
as the plain learner given the same answers.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import greenlet

from learners.evaluative.learner import (
    EvaluativeLearner,
    _global_rng_state,
    _set_global_rng_state,
)
from learners.teacher import BAD, GOOD, NO_FEEDBACK, BuiltInTeacher, EvaluativeQuery

ANSWERS = (GOOD, BAD, NO_FEEDBACK)
QUERY, PIECE, DONE = "query", "piece", "done"


class Abandoned(Exception):  # noqa: N818 (not an error: a branch not taken is dropped)
    """Thrown into a learner's run that is no longer wanted, to unwind it."""


class Relay(BuiltInTeacher):
    """The teacher of a learner run in a :class:`LearnerRun`: a query goes to its driver.

    moments: called with each moment a clip will show (the web teacher's
        ``moment_recorded``: its renderer draws it ahead), or None.
    """

    wants_snapshots = True

    def __init__(self, moments: Callable[[Any], None] | None = None) -> None:
        self._moments = moments

    def evaluate(self, query: EvaluativeQuery) -> int:
        return greenlet.getcurrent().parent.switch((QUERY, query))

    def moment_recorded(self, snapshot: Any) -> None:
        if self._moments is not None:
            self._moments(snapshot)


class LearnerRun:
    """``learner.learn(target)`` in a greenlet of its own, with its own random generators.

    :meth:`switch` runs it until it hands control back: ``(QUERY, query)`` (it waits for
    the answer, given to the next :meth:`switch`), ``(PIECE, None)`` (a branch's step or
    gradient step is done) or ``(DONE, None)`` (``learn`` returned). ``progress(record)``
    is called after every step, inside the run; ``pieces``: hand control back after every
    step and every gradient step.
    """

    def __init__(
        self,
        learner: EvaluativeLearner,
        target: int,
        progress: Callable[[dict[str, Any]], None] | None,
        pieces: bool = False,
        rng: dict[str, Any] | None = None,
    ) -> None:
        self.learner = learner
        self.progress = progress
        self.pieces = pieces
        self.rng = rng if rng is not None else _global_rng_state()
        self.done = False
        self._greenlet = greenlet.greenlet(self._main)
        self._target = int(target)
        learner.model.gradient_hook = self._on_gradient_step

    def _main(self, *_: Any) -> tuple[str, None]:
        self.learner.learn(self._target, progress=self._on_step)
        return (DONE, None)

    def _on_step(self, record: dict[str, Any]) -> None:
        if self.progress is not None:
            self.progress(record)
        if self.pieces:
            greenlet.getcurrent().parent.switch((PIECE, None))

    def _on_gradient_step(self) -> None:
        if self.pieces:  # a branch's piece: one gradient step (8 make a step with training)
            greenlet.getcurrent().parent.switch((PIECE, None))

    def switch(self, value: Any = None) -> tuple[str, Any]:
        """Run until the learner hands control back (see the class doc)."""
        return self._enter(lambda: self._greenlet.switch(value))

    def abandon(self) -> None:
        """Unwind the run (it is not resumed again)."""
        if self.done or not self._greenlet:  # ended, or never started
            self.done = True
            return

        def unwind() -> tuple[str, None]:
            try:
                self._greenlet.throw(Abandoned)
            except Abandoned:
                pass
            return (DONE, None)

        self._enter(unwind)
        self.done = True

    def _enter(self, call: Callable[[], Any]) -> tuple[str, Any]:
        outer = _global_rng_state()
        _set_global_rng_state(self.rng)
        try:
            message = call()
        finally:
            self.rng = _global_rng_state()
            _set_global_rng_state(outer)
        if message[0] == DONE:
            self.done = True
        return message


@dataclass
class Branch:
    """One answer's run of query t's step and what follows, up to its next query."""

    answer: int
    learner: EvaluativeLearner
    run: LearnerRun
    transitions: list[dict[str, Any]] = field(default_factory=list)
    started: bool = False  # query t asked again and answered
    pending: tuple[str, Any] | None = None  # the message it stopped at (QUERY or DONE)
    failed: bool = False  # stopped short (not the same query, or too many steps)
    steps: int = 0

    @property
    def ready(self) -> bool:
        return self.pending is not None


class Branches:
    """Look-ahead branches of one live learner (see the module doc).

    make_learner: builds a spare learner (the same task, algorithm, settings and seed as
        the live one, with a :class:`Relay` teacher), called when one is first needed.
    target: the training target the live learner runs to.
    moments: the relay's ``moments`` callback for branch learners (draw their moments).
    max_steps: a branch that has not reached its next query after this many steps stops
        (it is then not adopted: the live learner takes the answer).
    """

    def __init__(
        self,
        make_learner: Callable[[], EvaluativeLearner],
        target: int,
        moments: Callable[[Any], None] | None = None,
        max_steps: int = 200,
    ) -> None:
        self._make_learner = make_learner
        self.target = int(target)
        self._moments = moments
        self.max_steps = int(max_steps)
        self._spares: list[EvaluativeLearner] = []
        self._made = 0
        self._query: EvaluativeQuery | None = None
        self._live: LearnerRun | None = None
        self._start: dict[str, Any] | None = None
        self.branches: dict[int, Branch] = {}
        self.adopted = 0  # answers whose branch became the learner (for tests, benchmarks)
        self.computed = 0  # branches started

    # -- the live learner --------------------------------------------------------------
    def live_run(
        self, learner: EvaluativeLearner, progress: Callable[[dict[str, Any]], None]
    ) -> LearnerRun:
        """The live learner's run (its teacher becomes a relay; it keeps its step starts)."""
        learner.env.teacher = Relay(self._moments)
        learner.keep_step_starts()
        return LearnerRun(learner, self.target, progress)

    def asked(self, live: LearnerRun, query: EvaluativeQuery) -> None:
        """The live run waits on ``query``: branches for its answers may start."""
        self.drop()
        self._live, self._query = live, query
        self._start = live.learner.step_start

    @property
    def training(self) -> bool:
        """Whether the learner trains after the pending query's step (past SB3's
        ``learning_starts``); before, every answer's next steps are the same random ones."""
        if self._query is None or self._live is None:
            return False
        return int(self._query.step) > int(self._live.learner.model.learning_starts)

    @property
    def first_query(self) -> bool:
        """Whether the pending query is the learner's first (no answer taken yet)."""
        return self._live is not None and self._live.learner.env.counts.queries == 0

    @property
    def built(self) -> int:
        """Spare learners built so far."""
        return self._made

    @property
    def pending_step(self) -> int | None:
        """The step of the query the branches are for (None: none)."""
        return None if self._query is None else int(self._query.step)

    # -- pieces ----------------------------------------------------------------------------
    def spare_needed(self) -> bool:
        return not self._spares and self._made < len(ANSWERS)

    def make_spare(self) -> None:
        """Build one spare learner (about as long as a trial's learner takes to build)."""
        learner = self._make_learner()
        learner.env.teacher = Relay(self._moments)
        learner.keep_step_starts()
        self._spares.append(learner)
        self._made += 1

    def order(self) -> list[int]:
        """The answers, most given so far first (U, T, Y on ties)."""
        counts = self._live.learner.env.counts if self._live is not None else None
        given = {
            GOOD: counts.positive if counts else 0,
            BAD: counts.negative if counts else 0,
            NO_FEEDBACK: counts.no_feedback if counts else 0,
        }
        return sorted(ANSWERS, key=lambda a: (-given[a], ANSWERS.index(a)))

    def start(self, answer: int) -> bool:
        """Start the branch of ``answer`` on a spare learner; False if none is free."""
        if self._start is None or answer in self.branches or not self._spares:
            return False
        learner = self._spares.pop()
        learner.restore_step(self._start, self._live.learner)
        run = LearnerRun(learner, self.target, None, pieces=True, rng=dict(self._start["rng"]))
        branch = Branch(answer, learner, run)
        learner.env.on_transition = lambda **row: branch.transitions.append(row)
        branch.run.progress = lambda record: self._count(branch)
        self.branches[answer] = branch
        self.computed += 1
        return True

    def _count(self, branch: Branch) -> None:
        branch.steps += 1

    def step(self, answer: int) -> bool:
        """One piece of ``answer``'s branch (a step, or its first query); False: it is ready."""
        branch = self.branches.get(answer)
        if branch is None or branch.ready:
            return False
        message = branch.run.switch(branch.answer if branch.started else None)
        while True:
            kind, value = message
            if kind == QUERY and not branch.started:
                if self._query is None or int(value.step) != int(self._query.step):
                    branch.failed = True  # not the step it was started for
                    branch.pending = (DONE, None)
                    branch.run.abandon()
                    return False
                branch.started = True
                message = branch.run.switch(branch.answer)
                continue
            if kind == PIECE:
                if branch.steps >= self.max_steps:
                    branch.failed = True
                    branch.pending = (DONE, None)
                    branch.run.abandon()
                    return False
                return True
            branch.pending = message  # its next query, or the end of training
            return False

    def ready_queries(self) -> Iterable[tuple[int, EvaluativeQuery]]:
        """(answer, next query) of every branch stopped at its next query."""
        for answer, branch in self.branches.items():
            if branch.pending is not None and branch.pending[0] == QUERY:
                yield answer, branch.pending[1]

    # -- the answer ------------------------------------------------------------------------
    def adopt(self, answer: int) -> Branch | None:
        """The branch of ``answer``, to become the learner; the others are dropped.

        None if there is none that can be: the live learner then takes the answer. A branch
        still computing is adopted as it is (its run goes on from where it is).
        """
        branch = self.branches.pop(answer, None)
        usable = branch is not None and branch.started and not branch.failed
        self.drop()
        if not usable:
            if branch is not None:
                self._release(branch)
            return None
        assert branch is not None
        self.adopted += 1
        return branch

    def retire(self, run: LearnerRun) -> None:
        """The former live learner, replaced by a branch: unwound, kept as a spare."""
        run.abandon()
        run.learner.env.on_transition = None
        self._spares.append(run.learner)

    def drop(self) -> None:
        """Drop every branch (their learners become spares again)."""
        for branch in self.branches.values():
            self._release(branch)
        self.branches.clear()
        self._query = self._start = None

    def _release(self, branch: Branch) -> None:
        branch.run.abandon()
        branch.learner.env.on_transition = None
        self._spares.append(branch.learner)


def learn_with_branches(
    learner: EvaluativeLearner,
    branches: Branches,
    ask: Callable[[EvaluativeQuery], int],
    progress: Callable[[dict[str, Any]], None],
    on_adopt: Callable[[Branch], None] | None = None,
) -> EvaluativeLearner:
    """Train ``learner`` to ``branches.target``, each query answered by ``ask(query)``.

    While ``ask`` waits, whoever drives the branches (the web teacher's look-ahead) may
    run them; on the answer, its branch becomes the learner if there is one
    (``on_adopt(branch)`` is called first: the caller's references move to
    ``branch.learner``, and the branch's steps are in ``branch.transitions``). Returns the
    learner that ended the training. ``progress`` is called after every step the learner
    takes live (not for a branch's steps before it is adopted).
    """
    live = branches.live_run(learner, progress)
    message = live.switch()
    while message[0] == QUERY:
        query = message[1]
        branches.asked(live, query)
        answer = ask(query)
        branch = branches.adopt(answer)
        if branch is None:
            message = live.switch(answer)
            continue
        branches.retire(live)
        if on_adopt is not None:
            on_adopt(branch)
        live = branch.run
        live.progress, live.pieces = progress, False
        message = branch.pending if branch.pending is not None else live.switch(None)
        while message[0] == PIECE:
            message = live.switch(None)
    branches.drop()
    return live.learner

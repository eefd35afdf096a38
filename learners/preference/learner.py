"""The preference learner: asks a teacher "which clip is better?" and updates its belief.

One :class:`PreferenceLearner` is one run of one method on one task. The study server
runs it in a worker process with the web teacher; the sweeps run it with the oracle. Its
whole state (answers so far, belief samples, random generator, strategy state) is a JSON
dictionary (:meth:`PreferenceLearner.state_dict`), saved after every answer, from which a
restarted worker resumes exactly (:meth:`PreferenceLearner.from_state`): the next query is
the one the interrupted worker would have asked.

Look-ahead (for the study server, so a participant does not wait for the machine):
while the teacher is being asked (inside ``teacher.compare``), :meth:`PreferenceLearner.look_ahead`
learns each possible answer on a copy of the learner's state (belief, random generator,
strategy) and chooses the query that would follow it; when the answer arrives,
:meth:`step` adopts the matching branch instead of computing it again. A branch is the
very computation :meth:`step` would do (same random numbers, same order), so the query
sequence is the same with and without look-ahead; the branch of the other answer is
dropped. A branch that chose the next query leaves it "planned" (saved in
:meth:`state_dict`), so a restarted worker asks that query without choosing again.
A branch can also be computed in pieces (:meth:`PreferenceLearner.look_ahead_pieces`, a
generator that pauses within the MH chain, so a caller notices an answer meanwhile), and
both answers' branches at once (:meth:`PreferenceLearner.look_ahead_both_pieces`: their
chains share their random numbers and run in lockstep), with the same results.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import Any

import numpy as np

from learners.preference.belief_models import (
    SamplingBasedBelief,
    drain,
    lockstep_update_pieces,
)
from learners.preference.config import PreferenceConfig, preset
from learners.preference.data_types import FragmentKey, Preference, PreferenceQuery
from learners.preference.features import TRUE_THETA
from learners.preference.metrics import alignment
from learners.preference.pool import config_pool
from learners.preference.query_strategies import make_strategy
from learners.preference.robot_pool import load_robot_pool
from learners.preference.teachers import QuerySkipped
from learners.preference.trajectory import TrajectoryPool
from learners.preference.user_models import SoftmaxUser
from learners.teacher import Segment, Teacher
from sim.catalog import REAL_TASK_NAMES

Progress = Callable[[dict[str, Any]], None]


@dataclass
class LookAheadBranch:
    """The learner's state after one possible answer to the pending query (not yet adopted).

    k: the index of the pending query; answer: 0 or 1.
    belief, rng, strategy: copies with the answer learnt (and the next query chosen).
    next_keys: the query that follows the answer (None when the budget is then spent).
    next_segments: its two segments, as :meth:`PreferenceLearner.step` will show them.
    """

    k: int
    answer: int
    belief: SamplingBasedBelief
    rng: np.random.Generator
    strategy: Any
    next_keys: tuple[FragmentKey, FragmentKey] | None
    next_segments: tuple[Segment, Segment] | None


class PreferenceLearner:
    """Learns the reward weights theta of r = theta^T phi from pairwise answers.

    task: a task name (``learners.profiles``; a real one takes its simulated twin's features).
    method: "drpl", "drpl-ss", "random_fragment" or "full_trajectory".
    teacher: anything with ``compare(a, b) -> 0 | 1`` (oracle, scripted, web teacher).
    config: hyperparameters; None takes the task's Table 5 preset.
    seed: the learner's randomness (query choice and MH sampling).
    pool: the trajectory pool; None loads (or collects) the cached one of the config.
    true_theta: weights to report alignment against; None takes ``teacher.theta`` when the
        teacher has one (the synthetic teachers), else no alignment is reported.
    """

    def __init__(
        self,
        task: str,
        method: str,
        teacher: Teacher,
        config: PreferenceConfig | None = None,
        seed: int = 0,
        pool: TrajectoryPool | None = None,
        true_theta: np.ndarray | None = None,
    ) -> None:
        self.task, self.method, self.teacher, self.seed = task, method, teacher, seed
        self.config = config or preset(task)
        if pool is None and task in REAL_TASK_NAMES:  # the pool collected on the arm
            pool = load_robot_pool(task, cache_dir=self.config.resolved_cache_dir())
        elif pool is None:
            pool = config_pool(task, self.config)
        if pool.task != task:
            raise ValueError(f"the pool is of task {pool.task!r}, not {task!r}")
        self.pool = pool
        if true_theta is None:
            true_theta = getattr(teacher, "theta", None)
        self.true_theta = None if true_theta is None else np.asarray(true_theta, float)
        self.rng = np.random.default_rng(seed)
        self.belief = SamplingBasedBelief(
            pool.dim,
            SoftmaxUser(self.config.beta),
            self.rng,
            num_samples=self.config.num_samples,
            burnin=self.config.burnin,
            thin=self.config.thin,
            proposal_sigma=self.config.proposal_sigma,
        )
        self.strategy = make_strategy(method, pool, self.config)
        self.answers: list[dict[str, Any]] = []
        # look-ahead: the next query when a branch chose it already, the query being asked
        self.planned: tuple[FragmentKey, FragmentKey] | None = None
        self.pending: tuple[int, FragmentKey, FragmentKey, Segment, Segment] | None = None
        self._branches: dict[int, LookAheadBranch] = {}

    @property
    def feature_names(self) -> list[str]:
        """Names of the reward features, in the order of :meth:`estimate`."""
        return list(self.pool.feature_names)

    @property
    def queries(self) -> int:
        """Queries asked so far (skipped ones included)."""
        return len(self.answers)

    @property
    def done(self) -> bool:
        """Whether the query budget is spent."""
        return self.queries >= self.config.queries

    def estimate(self) -> np.ndarray:
        """The learned theta: the posterior mean, normalised to unit length."""
        return self.belief.mean

    def alignment(self) -> float | None:
        """Cosine between the estimate and the true theta (None if it is unknown)."""
        return None if self.true_theta is None else alignment(self.estimate(), self.true_theta)

    def report(self) -> dict[str, Any]:
        """What ``progress`` receives: queries, alignment (if known) and theta."""
        out: dict[str, Any] = {
            "queries": self.queries,
            "theta": self.estimate().tolist(),
            "method": self.method,
        }
        a = self.alignment()
        if a is not None:
            out["alignment"] = a
        return out

    def step(self) -> dict[str, Any]:
        """Ask one query, learn from the answer and return :meth:`report` with the answer."""
        if self.done:
            raise RuntimeError(f"the budget of {self.config.queries} queries is spent")
        k = self.queries
        if self.planned is not None:  # chosen by the adopted look-ahead branch
            key_a, key_b = self.planned
            self.planned = None
        else:
            key_a, key_b = self.strategy.select(k, self.belief, self.rng)
        seg_a, seg_b = self._segments(k, key_a, key_b)
        self.pending, self._branches = (k, key_a, key_b, seg_a, seg_b), {}
        try:
            try:
                answer: int | None = int(self.teacher.compare(seg_a, seg_b))
            except QuerySkipped:
                answer = None
            if answer not in (0, 1, None):
                raise ValueError(f"teacher.compare must return 0 or 1, got {answer!r}")
            branch = self._branches.get(answer) if answer is not None else None
        finally:
            self.pending, self._branches = None, {}
        self.answers.append({"a": list(key_a), "b": list(key_b), "answer": answer})
        if branch is not None and branch.k == k:
            self._adopt(branch)
        elif answer is not None:
            query = PreferenceQuery(key_a, key_b, seg_a.features, seg_b.features)
            self.belief.update(Preference(query, answer))
        return {**self.report(), "answer": answer, "a": list(key_a), "b": list(key_b)}

    def _segments(self, k: int, key_a: FragmentKey, key_b: FragmentKey) -> tuple[Segment, Segment]:
        seg_a = self.pool.segment(*key_a, query=k, method=self.method, side=0)
        seg_b = self.pool.segment(*key_b, query=k, method=self.method, side=1)
        return seg_a, seg_b

    # -- look-ahead --------------------------------------------------------------------
    def pending_index(self) -> int | None:
        """The index of the query being asked now (inside ``teacher.compare``), else None."""
        return None if self.pending is None else self.pending[0]

    def first_preferred_probability(self) -> float | None:
        """P(answer 0) to the pending query under the current belief (None if none pending)."""
        if self.pending is None:
            return None
        _, _, _, seg_a, seg_b = self.pending
        diff = np.asarray(seg_a.features, float) - np.asarray(seg_b.features, float)
        p = self.belief.user_model.first_preferred_probability(self.belief.samples, diff[None])
        return float(np.mean(p))

    def look_ahead(self, answer: int) -> LookAheadBranch | None:
        """While the pending query is asked: learn ``answer`` on a copy, choose what follows.

        The branch is kept until the answer arrives (then :meth:`step` adopts it if it is
        this answer) and returned, so that the caller can prepare the next query's clips
        (``next_segments``). None when no query is pending. Computing a branch twice
        returns the kept one.
        """
        return drain(self.look_ahead_pieces(answer))

    def look_ahead_pieces(self, answer: int) -> Generator[None, None, LookAheadBranch | None]:
        """:meth:`look_ahead` in pieces (a generator: it pauses within the MH chain).

        Its value is the branch. Stopped before its end (the answer came, or another
        query is pending), it keeps nothing; a branch finished after its query was
        answered is not kept either.
        """
        if self.pending is None or answer not in (0, 1):
            return None
        if answer in self._branches:
            return self._branches[answer]
        k = self.pending[0]
        belief, rng, strategy, preference = self._branch_copy(answer)
        yield from belief.update_pieces(preference)
        return self._branch_end(k, answer, belief, rng, strategy)

    def look_ahead_both_pieces(
        self, answered: Callable[[], int | None] | None = None
    ) -> Generator[None, None, dict[int, LookAheadBranch]]:
        """Both answers' branches at once, in pieces: their MH chains run in lockstep
        (:func:`~learners.preference.belief_models.lockstep_update_pieces`: about the cost
        of one), then each chooses its next query. Its value maps answer -> branch (empty
        when no query is pending); the branches are the ones :meth:`look_ahead` computes.

        answered: returns the answer once it is known (else None): after the chains, that
        answer's branch chooses its next query first and the other's is not computed (a
        caller finishing the plan on the answer path does only the answer's work).
        """
        if self.pending is None:
            return {}
        k = self.pending[0]
        todo = [a for a in (0, 1) if a not in self._branches]
        copies = dict(zip(todo, (self._branch_copy(a) for a in todo), strict=True))
        if copies:
            beliefs = [c[0] for c in copies.values()]
            yield from lockstep_update_pieces(beliefs, [c[3] for c in copies.values()])
        known = answered() if answered is not None else None
        order = sorted(copies, key=lambda a: a != known)  # the answered one first
        for answer in order:
            belief, rng, strategy, _ = copies[answer]
            if self._branch_end(k, answer, belief, rng, strategy) is None:
                return {}
            if answered is not None and answered() is not None:
                break  # the answer is known: the other branch is not needed
            yield
        return dict(self._branches)

    def _branch_copy(self, answer: int) -> tuple[SamplingBasedBelief, Any, Any, Preference]:
        """Copies of the belief, generator and strategy for a branch, and its answer."""
        _, key_a, key_b, seg_a, seg_b = self.pending
        rng = np.random.Generator(type(self.rng.bit_generator)())
        rng.bit_generator.state = self.rng.bit_generator.state
        belief = copy.copy(self.belief)
        belief.rng = rng
        belief.dataset = list(self.belief.dataset)
        belief.samples = self.belief.samples.copy()
        strategy = copy.copy(self.strategy)
        strategy.load_state_dict(copy.deepcopy(self.strategy.state_dict()))
        query = PreferenceQuery(key_a, key_b, seg_a.features, seg_b.features)
        return belief, rng, strategy, Preference(query, answer)

    def _branch_end(
        self, k: int, answer: int, belief: SamplingBasedBelief, rng: Any, strategy: Any
    ) -> LookAheadBranch | None:
        """A branch's next query chosen after its belief learnt the answer; kept while its
        query is pending (None, nothing kept, once it was answered meanwhile)."""
        if self.pending is None or self.pending[0] != k:  # answered meanwhile: moot
            return None
        next_keys, next_segments = None, None
        if k + 1 < self.config.queries:
            next_keys = strategy.select(k + 1, belief, rng)
            next_segments = self._segments(k + 1, *next_keys)
        branch = LookAheadBranch(k, answer, belief, rng, strategy, next_keys, next_segments)
        self._branches[answer] = branch
        return branch

    def _adopt(self, branch: LookAheadBranch) -> None:
        """Take over a look-ahead branch's state: what learning its answer would have left."""
        self.belief.adopt(branch.belief)
        self.rng.bit_generator.state = branch.rng.bit_generator.state
        self.strategy.load_state_dict(branch.strategy.state_dict())
        self.planned = branch.next_keys

    def run(self, progress: Progress | None = None) -> np.ndarray:
        """Ask queries until the budget is spent; ``progress(dict)`` after each answer."""
        while not self.done:
            info = self.step()
            if progress is not None:
                progress(info)
        return self.estimate()

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume this run, JSON-serialisable."""
        return {
            "task": self.task,
            "method": self.method,
            "seed": self.seed,
            "config": self.config.to_dict(),
            "answers": [dict(a) for a in self.answers],
            "rng": self.rng.bit_generator.state,
            "samples": self.belief.samples.tolist(),
            "strategy": self.strategy.state_dict(),
            "planned": None if self.planned is None else [list(k) for k in self.planned],
        }

    @classmethod
    def from_state(
        cls,
        state: dict[str, Any],
        teacher: Teacher,
        pool: TrajectoryPool | None = None,
        true_theta: np.ndarray | None = None,
    ) -> PreferenceLearner:
        """A learner that continues the run saved by :meth:`state_dict`."""
        learner = cls(
            state["task"],
            state["method"],
            teacher,
            config=PreferenceConfig.from_dict(state["config"]),
            seed=state["seed"],
            pool=pool,
            true_theta=true_theta,
        )
        data = []
        for rec in state["answers"]:
            learner.answers.append(dict(rec))
            if rec["answer"] is None:
                continue
            a, b = tuple(rec["a"]), tuple(rec["b"])
            q = PreferenceQuery(a, b, learner.pool.features(*a), learner.pool.features(*b))
            data.append(Preference(q, int(rec["answer"])))
        learner.belief.set_dataset(data)
        learner.belief.samples = np.asarray(state["samples"], dtype=float)
        learner.rng.bit_generator.state = state["rng"]
        learner.strategy.load_state_dict(state.get("strategy", {}))
        planned = state.get("planned")
        if planned:
            learner.planned = (tuple(planned[0]), tuple(planned[1]))
        return learner


def true_theta(task: str) -> np.ndarray:
    """The documented true theta of a task (see :mod:`learners.preference.features`)."""
    from learners.preference.features import sim_twin

    return TRUE_THETA[sim_twin(task)].copy()

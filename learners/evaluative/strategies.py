"""Query strategies: when the evaluative learner asks its teacher for feedback.

One small class per rule of the paper: ``sac`` never asks, ``ef`` asks with a probability
p at every step (EF-100%, EF-50%, EF-25%), ``dref`` asks when the current abstract state's
UCB rank is within the rank threshold k (Algorithm 1). Each strategy is seeded and its state
(counts, RNG) is part of the learner's checkpoint.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from learners.catalog import DREF, EF_MATCH, SAC
from learners.evaluative.config import ConfigError, EvaluativeConfig, check_algo, ef_probability


class QueryStrategy(Protocol):
    """Decides at each environment step whether to ask the teacher.

    ``may_query`` is False for a strategy that never asks (``FeedbackEnv`` then hands its
    teacher no moments to draw ahead, and the learner's actor ignores its human critic).
    """

    name: str
    may_query: bool

    def should_query(self, abstract_state: np.ndarray) -> bool:
        """True to ask the teacher about the step taken in ``abstract_state``."""
        ...

    def observe(self, abstract_state: np.ndarray, feedback: int, predicted: float) -> None:
        """Record an answer (+1/-1; 0 is no feedback) and the human critic's H(s, a) for it."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume (for checkpoints)."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`state_dict`."""
        ...


class NeverQuery:
    """Plain SAC: never asks."""

    name = SAC
    may_query = False  # (FeedbackEnv hands its teacher no moments to draw ahead)

    def should_query(self, abstract_state: np.ndarray) -> bool:
        """Never."""
        return False

    def observe(self, abstract_state: np.ndarray, feedback: int, predicted: float) -> None:
        """Nothing to record."""

    def state_dict(self) -> dict[str, Any]:
        """No state."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """No state."""


class ProbabilisticQuery:
    """EF-p%: asks at every step with probability p, independently of the state."""

    may_query = True

    def __init__(self, probability: float, seed: int = 0, name: str | None = None) -> None:
        if not 0.0 <= probability <= 1.0:
            raise ConfigError(f"query probability must be in [0, 1], got {probability}")
        self.probability = probability
        self.name = name or f"ef-{round(probability * 100)}"
        self.rng = np.random.default_rng(seed)

    def should_query(self, abstract_state: np.ndarray) -> bool:
        """A Bernoulli(p) draw from the strategy's own seeded generator."""
        return bool(self.rng.random() < self.probability)

    def observe(self, abstract_state: np.ndarray, feedback: int, predicted: float) -> None:
        """EF does not adapt."""

    def state_dict(self) -> dict[str, Any]:
        """The generator's state."""
        return {"rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore the generator."""
        self.rng.bit_generator.state = state["rng"]


class DrefQuery:
    """DREF (Algorithm 1): ask where the human critic is wrong or rarely told.

    For every abstract state g seen so far it keeps n(g), the number of feedbacks received
    in g, and aRPE(g), the running mean of |h - H(s, a)| over them; N = sum of n(g). It asks
    when ``ucb_rank(g) <= rank_threshold``, where the rank is the number of abstract states
    whose UCB(g') = aRPE(g') + c sqrt(2N / (n(g') + 1)) is strictly higher.

    rank_threshold, ucb_c: k and c (Table 4).
    count_no_feedback: where the appendix is silent, the authors' code (default True) counts
        an answered "no feedback" (h = 0) in n(g), N and aRPE(g) like a feedback of 0 (its
        error is |0 - H(s, a)|): a person's Y tells DREF the state has been asked about.
        False is this project's earlier rule: a Y leaves the state as uncertain as before.
    rank_over_feedback: the authors' code (default True) ranks g only among abstract states
        that have had feedback (n > 0), so an unasked state competes with the told ones
        only. False is the earlier rule: every state seen so far (n = 0, aRPE = 0 from its
        first visit) takes part in the rank.

    A state counts as seen from its first visit either way (it gets a row in the table).
    """

    name = DREF
    may_query = True

    def __init__(
        self,
        rank_threshold: int,
        ucb_c: float,
        count_no_feedback: bool = True,
        rank_over_feedback: bool = True,
    ) -> None:
        self.rank_threshold = int(rank_threshold)
        self.ucb_c = float(ucb_c)
        self.count_no_feedback = bool(count_no_feedback)
        self.rank_over_feedback = bool(rank_over_feedback)
        self.index: dict[bytes, int] = {}
        self.counts = np.zeros(0, dtype=np.float64)
        self.arpe = np.zeros(0, dtype=np.float64)

    @property
    def total_feedback(self) -> int:
        """N: feedback received so far, over all abstract states."""
        return int(self.counts.sum())

    def _key(self, abstract_state: np.ndarray) -> bytes:
        return np.packbits(np.asarray(abstract_state, dtype=bool)).tobytes() + bytes(
            [len(abstract_state) % 256]
        )

    def _slot(self, abstract_state: np.ndarray) -> int:
        key = self._key(abstract_state)
        slot = self.index.get(key)
        if slot is None:
            slot = len(self.index)
            self.index[key] = slot
            self.counts = np.append(self.counts, 0.0)
            self.arpe = np.append(self.arpe, 0.0)
        return slot

    def ucb(self) -> np.ndarray:
        """UCB(g) of every seen abstract state, in order of first visit."""
        n_total = self.counts.sum()
        return self.arpe + self.ucb_c * np.sqrt(2.0 * n_total / (self.counts + 1.0))

    def ucb_rank(self, abstract_state: np.ndarray) -> int:
        """How many ranked abstract states score strictly higher than this one (0 = top).

        Ranked: those with feedback (``rank_over_feedback``) or every seen one.
        """
        slot = self._slot(abstract_state)
        scores = self.ucb()
        higher = scores > scores[slot]
        if self.rank_over_feedback:
            higher &= self.counts > 0
        return int(np.count_nonzero(higher))

    def should_query(self, abstract_state: np.ndarray) -> bool:
        """Ask when the rank is within the threshold k."""
        return self.ucb_rank(abstract_state) <= self.rank_threshold

    def observe(self, abstract_state: np.ndarray, feedback: int, predicted: float) -> None:
        """Update n(g) and the running mean aRPE(g) with |h - H(s, a)| (h = 0: see above)."""
        if feedback == 0 and not self.count_no_feedback:
            return
        slot = self._slot(abstract_state)
        self.counts[slot] += 1.0
        error = abs(float(feedback) - float(predicted))
        self.arpe[slot] += (error - self.arpe[slot]) / self.counts[slot]

    def state_dict(self) -> dict[str, Any]:
        """The table of seen abstract states."""
        return {
            "keys": list(self.index),
            "counts": self.counts.tolist(),
            "arpe": self.arpe.tolist(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore the table."""
        self.index = {bytes(k): i for i, k in enumerate(state["keys"])}
        self.counts = np.asarray(state["counts"], dtype=np.float64)
        self.arpe = np.asarray(state["arpe"], dtype=np.float64)


StrategyFactory = Callable[[str, EvaluativeConfig, int], QueryStrategy]


def _never(algo: str, config: EvaluativeConfig, seed: int) -> QueryStrategy:
    return NeverQuery()


def _dref(algo: str, config: EvaluativeConfig, seed: int) -> QueryStrategy:
    return DrefQuery(
        config.rank_threshold,
        config.ucb_c,
        count_no_feedback=config.dref_count_no_feedback,
        rank_over_feedback=config.dref_rank_over_feedback,
    )


def _matched(algo: str, config: EvaluativeConfig, seed: int) -> QueryStrategy:
    if config.query_probability is None:
        raise ConfigError(
            "ef-match needs query_probability (the DREF run's measured query fraction); "
            "run it through `dualguide simulate`, which reads it from the DREF run"
        )
    # An own stream, distinct from the env's and SB3's, so asking does not shift them.
    return ProbabilisticQuery(config.query_probability, seed=seed + 7919, name=algo)


def _ef_rate(algo: str, config: EvaluativeConfig, seed: int) -> QueryStrategy:
    return ProbabilisticQuery(ef_probability(algo), seed=seed + 7919, name=algo)


@dataclass(frozen=True)
class EvaluativeAlgorithm:
    """One evaluative algorithm: its query strategy and what reports and sweeps ask of it.

    name: its name in configs, run files and study conditions (``dref``, ``ef-50``).
    factory: builds its query strategy from (name, config, seed).
    label: how plots and tables name it (``DREF``, ``EF-50%``).
    asks: whether it asks a teacher at all (False: plain SAC, which needs none).
    by_rank: whether it asks by the abstract states' UCB rank (DREF); its runs go first
        in a sweep, since matched runs read their rate from them.
    matched: whether its rate is the measured rate of the same seed's ``by_rank`` run
        (``ef-match``; simulation only).
    rate: its fixed fraction of steps queried (EF's p / 100, plain SAC's 0); None where
        the rate is measured, not set.
    """

    name: str
    factory: StrategyFactory
    label: str
    asks: bool = True
    by_rank: bool = False
    matched: bool = False
    rate: float | None = None


#: The named evaluative algorithms; every ``ef-<p>`` (0 < p <= 100) is EF at that rate
#: (:func:`algorithm` builds its entry).
STRATEGIES: dict[str, EvaluativeAlgorithm] = {
    a.name: a
    for a in (
        EvaluativeAlgorithm(SAC, _never, "SAC", asks=False, rate=0.0),
        EvaluativeAlgorithm(DREF, _dref, "DREF", by_rank=True),
        EvaluativeAlgorithm(EF_MATCH, _matched, "EF-match", matched=True),
    )
}


def algorithm(algo: str) -> EvaluativeAlgorithm:
    """The registry entry of an algorithm name, or :class:`ConfigError` naming the known."""
    check_algo(algo)
    if algo in STRATEGIES:
        return STRATEGIES[algo]
    p = ef_probability(algo)
    return EvaluativeAlgorithm(algo, _ef_rate, f"EF-{algo[3:]}%", rate=p)


#: The algorithm that asks by rank (DREF): the one whose runs ``matched`` ones follow.
RANKED: EvaluativeAlgorithm = next(a for a in STRATEGIES.values() if a.by_rank)


def make_strategy(algo: str, config: EvaluativeConfig, seed: int) -> QueryStrategy:
    """The query strategy of an algorithm name (``sac``, ``ef-<p>``, ``ef-match``, ``dref``).

    ``ef-match`` takes p from ``config.query_probability`` (the sweep sets it from the
    finished DREF run of the same task, seed and budget).
    """
    entry = algorithm(algo)
    return entry.factory(algo, config, seed)


def ucb_scores(arpe: np.ndarray, counts: np.ndarray, ucb_c: float) -> np.ndarray:
    """UCB(g) for given aRPE and n arrays (the formula, for readers and tests)."""
    n_total = float(np.sum(counts))
    return np.asarray(arpe) + ucb_c * np.sqrt(2.0 * n_total / (np.asarray(counts) + 1.0))


__all__ = [
    "DrefQuery",
    "EvaluativeAlgorithm",
    "RANKED",
    "NeverQuery",
    "ProbabilisticQuery",
    "QueryStrategy",
    "STRATEGIES",
    "algorithm",
    "make_strategy",
    "ucb_scores",
]

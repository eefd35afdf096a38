"""Query strategies: when the evaluative learner asks its teacher for feedback.

One small class per rule of the paper: ``sac`` never asks, ``ef`` asks with a probability
p at every step (EF-100%, EF-50%, EF-25%), ``dref`` asks when the current abstract state's
UCB rank is within the rank threshold k (Algorithm 1). Each strategy is seeded and its state
(counts, RNG) is part of the learner's checkpoint.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from learners.evaluative.config import ConfigError, EvaluativeConfig, check_algo


class QueryStrategy(Protocol):
    """Decides at each environment step whether to ask the teacher."""

    name: str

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

    name = "sac"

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

    def __init__(self, probability: float, seed: int = 0) -> None:
        if not 0.0 <= probability <= 1.0:
            raise ConfigError(f"query probability must be in [0, 1], got {probability}")
        self.probability = probability
        self.name = f"ef-{round(probability * 100)}"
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
    when ``ucb_rank(g) <= rank_threshold``, where the rank is the number of seen abstract
    states whose UCB(g') = aRPE(g') + c sqrt(2N / (n(g') + 1)) is strictly higher.

    Choices where the appendix is silent: a state counts as seen from its first visit (with
    n = 0, aRPE = 0), so a new state competes at once with the highest exploration bonus;
    only real feedback (+1/-1) updates n, N and aRPE — a "no feedback" answer leaves the
    state as uncertain as before, so DREF may ask there again.
    """

    name = "dref"

    def __init__(self, rank_threshold: int, ucb_c: float) -> None:
        self.rank_threshold = int(rank_threshold)
        self.ucb_c = float(ucb_c)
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
        """How many seen abstract states score strictly higher than this one (0 = top)."""
        slot = self._slot(abstract_state)
        scores = self.ucb()
        return int(np.count_nonzero(scores > scores[slot]))

    def should_query(self, abstract_state: np.ndarray) -> bool:
        """Ask when the rank is within the threshold k."""
        return self.ucb_rank(abstract_state) <= self.rank_threshold

    def observe(self, abstract_state: np.ndarray, feedback: int, predicted: float) -> None:
        """Update n(g) and the running mean aRPE(g) with |h - H(s, a)|."""
        if feedback == 0:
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


def make_strategy(algo: str, config: EvaluativeConfig, seed: int) -> QueryStrategy:
    """The query strategy of an algorithm name (``sac``, ``ef-100|50|25``, ``dref``)."""
    check_algo(algo)
    if algo == "sac":
        return NeverQuery()
    if algo == "dref":
        return DrefQuery(config.rank_threshold, config.ucb_c)
    percent = int(algo.split("-")[1])
    # An own stream, distinct from the env's and SB3's, so asking does not shift them.
    return ProbabilisticQuery(percent / 100.0, seed=seed + 7919)


def ucb_scores(arpe: np.ndarray, counts: np.ndarray, ucb_c: float) -> np.ndarray:
    """UCB(g) for given aRPE and n arrays (the formula, for readers and tests)."""
    n_total = float(np.sum(counts))
    return np.asarray(arpe) + ucb_c * np.sqrt(2.0 * n_total / (np.asarray(counts) + 1.0))


__all__ = [
    "DrefQuery",
    "NeverQuery",
    "ProbabilisticQuery",
    "QueryStrategy",
    "make_strategy",
    "ucb_scores",
]

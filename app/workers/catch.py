"""Catch queries in a trial: which of its queries are preceded by a known-answer one.

A study's ``catch_rate`` r makes each of a trial's queries be preceded, with probability r,
by a catch query (``Query.catch``): a clip whose answer is known (the task's scripted
controller succeeding or failing; a pair with a clear winner under the true reward, see
the guidance type's ``catch_query``). Its answer is stored and scored
(:mod:`app.services.catch`), never given to the learner.

Whether query n is preceded by one is a pure function of the trial's learner seed and n,
so a restarted worker puts catch queries at the same query numbers (``seq``) and finds
their answers in the database, as it does for the learner's own queries.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from app.contracts.spec import CatchQuery, CatchSource

_DUE, _MAKE = 0xCA7C, 0xC1A5


class CatchPlan:
    """When a trial asks catch queries and what they are.

    rate: share of the learner's queries preceded by a catch query (0 < rate <= 0.5).
    seed: the trial's learner seed.
    make: builds a catch query from the source and a random generator (the guidance
        type's ``catch_query``).
    source: the trial's catch source, or a callable making it on first use.
    """

    def __init__(
        self,
        rate: float,
        seed: int,
        make: Callable[[CatchSource, np.random.Generator], CatchQuery],
        source: CatchSource | Callable[[], CatchSource],
    ) -> None:
        self.rate = float(rate)
        self.seed = int(seed)
        self.make = make
        self._source: Any = source
        self._due: list[bool] = []

    def due(self, n: int) -> bool:
        """Whether the learner's query ``n`` (0-based) is preceded by a catch query."""
        while len(self._due) <= n:
            i = len(self._due)
            draw = np.random.default_rng([self.seed, i, _DUE]).random()
            self._due.append(bool(draw < self.rate))
        return self._due[n]

    def before(self, n: int) -> int:
        """How many catch queries come before the learner's query ``n`` (and its own)."""
        return sum(self.due(i) for i in range(n))

    def query(self, n: int) -> CatchQuery:
        """The catch query before the learner's query ``n``."""
        if callable(self._source) and not hasattr(self._source, "clear_pair"):
            self._source = self._source()
        return self.make(self._source, np.random.default_rng([self.seed, n, _MAKE]))

"""Scoring catch queries: known-answer queries mixed into a trial to check attention.

A catch query (``Query.catch``) has an answer the guidance type knows beforehand
(``Query.expected_answer``; made by the type's ``catch_query``, see ``app.guidance``) and
never reaches the learner. A participant's catch accuracy is the share of their answered
catch queries answered as expected; the analysis page can leave out participants below a
threshold (``app.analysis``).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class CatchScore:
    """Answered catch queries and how many were answered as expected."""

    asked: int
    answered: int
    correct: int

    @property
    def accuracy(self) -> float | None:
        """correct / answered (None when no catch query has been answered)."""
        return self.correct / self.answered if self.answered else None


def catch_score(trials: Iterable[Any]) -> CatchScore:
    """The catch score over ``trials`` (``Trial`` rows with their queries and responses)."""
    asked = answered = correct = 0
    for trial in trials:
        for query in trial.queries:
            if not query.catch:
                continue
            asked += 1
            if query.response is not None:
                answered += 1
                correct += int(query.response.answer == query.expected_answer)
    return CatchScore(asked, answered, correct)

"""The study protocol of appendix 4 that every guidance type shares: tasks, texts, the survey.

What differs by guidance type (keys, budgets, default conditions, instructions, survey
question 2) is in the type's module (:mod:`app.guidance`); the lists of tasks and
algorithms and the default budgets are in :mod:`learners.catalog`.
"""

from __future__ import annotations

from dataclasses import dataclass

from learners import catalog
from learners.profiles import PROFILES

#: Task id -> the name pages show ("Reaching-Sim"), from the catalog: the simulated tasks.
TASKS: dict[str, str] = {name: entry.title for name, entry in catalog.TASKS.items()}
#: ... and every task, real ones included (for pages of studies that exist).
TASK_TITLES: dict[str, str] = {name: entry.title for name, entry in catalog.ALL_TASKS.items()}


def offered_tasks(robot_configured: bool) -> dict[str, str]:
    """The tasks a new study may choose: the real ones only where a robot is configured."""
    return {name: entry.title for name, entry in catalog.offered(robot_configured).items()}


#: The appendix's task descriptions shown in the instructions (each profile's).
TASK_DESCRIPTIONS: dict[str, str] = {name: p.instructions for name, p in PROFILES.items()}


@dataclass(frozen=True)
class SurveyQuestion:
    """One 1-5 rating asked per trial in the post-completion survey."""

    code: str
    text: str
    low: str
    high: str


def survey_questions(item: SurveyQuestion, n_trials: int = 3) -> tuple[SurveyQuestion, ...]:
    """Questions 1-3 of the appendix's post-completion survey, ``item`` being question 2."""
    q1 = SurveyQuestion(
        "E",
        f"Please rate your overall user experience for the {_count(n_trials)} trials.",
        "extremely unsatisfied",
        "extremely satisfied",
    )
    q3 = SurveyQuestion(
        "C",
        "How difficult was it for you to provide signals?",
        "extremely difficult",
        "extremely easy",
    )
    return (q1, item, q3)


def _count(n: int) -> str:
    words = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five", 6: "six"}
    return words.get(n, str(n))

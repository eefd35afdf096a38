"""The measures of the study analysis (appendix 4.2 and 4.4) and the words used to report them."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Measure:
    """One dependent variable and how a sentence about it is phrased.

    key: short name from the appendix ("T", "NFC", "E", "I", "C") or a column name.
    column: the column of the tidy table that holds the value.
    label: the name a reader sees ("Total training time").
    higher_is_better: True / False when the measure has a good direction, None when it has
        none (a generic numeric column): then the condition with the higher mean "wins".
    verb: the verb of the post-hoc sentence ("leads to", "is").
    more_phrase / less_phrase: what the higher / lower condition has ("more training time",
        "less training time"; "better", "worse").
    """

    key: str
    column: str
    label: str
    higher_is_better: bool | None
    verb: str
    more_phrase: str
    less_phrase: str
    source: str = ""

    @property
    def winner_is_higher(self) -> bool:
        """Whether the condition named first in a post-hoc sentence is the one with the higher mean."""
        return self.higher_is_better is not False

    @property
    def winner_phrase(self) -> str:
        """The comparative said of the condition named first ("less training time", "better")."""
        return self.more_phrase if self.winner_is_higher else self.less_phrase


def _trial_metric(key: str, label: str, more_phrase: str, less_phrase: str) -> Measure:
    """A count from the trial metrics, of which less is better."""
    return Measure(key, key, label, False, "leads to", more_phrase, less_phrase, "trial metrics")


def _rating(key: str, label: str, source: str) -> Measure:
    """A survey rating, of which higher is better."""
    return Measure(key, key, label, True, "is", "better", "worse", source)


TRAINING_TIME = _trial_metric(
    "T", "Total training time", "more training time", "less training time"
)
NO_FEEDBACK_COUNT = _trial_metric(
    "NFC",
    "No feedback count",
    "more \u201cno feedback\u201d responses",
    "fewer \u201cno feedback\u201d responses",
)
EXPERIENCE = _rating("E", "Overall experience", "survey Q1")
INTELLIGENCE = _rating("I", "Perceived intelligence", "survey Q2")
REWARD_MATCH = _rating("I", "Reward match", "survey Q2")
COGNITIVE_EASE = _rating("C", "Cognitive ease", "survey Q3")

EVALUATIVE_MEASURES: tuple[Measure, ...] = (
    TRAINING_TIME,
    NO_FEEDBACK_COUNT,
    EXPERIENCE,
    INTELLIGENCE,
    COGNITIVE_EASE,
)
"""Appendix 4.2: T, NFC, E, I, C."""

PREFERENCE_MEASURES: tuple[Measure, ...] = (EXPERIENCE, REWARD_MATCH, COGNITIVE_EASE)
"""Appendix 4.4: E, I (does the learned reward match the expectation), C."""

_PRESETS = {m.key: m for m in EVALUATIVE_MEASURES}


def measure_for(column: str, *, lower_is_better: bool = False, label: str | None = None) -> Measure:
    """The measure for a column: the appendix's phrasing for T/NFC/E/I/C, a neutral one otherwise.

    A column named like an appendix measure gets its words ("less training time", "better").
    Any other numeric column gets "higher <label>" / "lower <label>"; with
    ``lower_is_better`` the condition with the lower mean is named first.
    """
    preset = _PRESETS.get(column)
    if preset is not None and label is None:
        return preset
    name = label or column
    return Measure(
        key=column,
        column=column,
        label=name,
        higher_is_better=False if lower_is_better else None,
        verb="has",
        more_phrase=f"higher {name}",
        less_phrase=f"lower {name}",
    )

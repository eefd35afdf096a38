"""The order check: the same measure by trial position (1st/2nd/3rd) instead of by condition.

Counterbalancing (appendix 4.1: the six orders of three conditions) is meant to spread
learning and fatigue effects evenly over the conditions. Two things show whether it
worked: the design balance (each condition at each position equally often among the
analysed participants) and a repeated-measures ANOVA of the measure across positions.
A significant position effect is not an error, but it means the order mattered, and the
condition effect is only fair if the balance table is even.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import pandas as pd

from app.analysis.complete_cases import AnalysisInputError, complete_cases
from app.analysis.pformat import ordinal
from app.analysis.repeated_measures import Correction, MeasureAnalysis, analyse_measure
from app.contracts.measures import Measure


@dataclass
class OrderCheck:
    """The position analysis of one measure and the condition x position balance table."""

    analysis: MeasureAnalysis
    balance: pd.DataFrame
    balanced: bool

    def sentence(self) -> str:
        """One line on the design balance, for the report."""
        if self.balanced:
            return "Every condition appears equally often at every trial position."
        return (
            "The orders are not balanced: conditions do not appear equally often at every "
            "trial position, so a position effect can bias the condition comparison."
        )


def order_check(
    data: pd.DataFrame,
    measure: Measure,
    position: str,
    subject: str,
    condition: str,
    *,
    expected_subjects: Iterable[object] | None = None,
    correction: Correction = "holm",
    alpha: float = 0.05,
    condition_order: Sequence[str] | None = None,
) -> OrderCheck:
    """Analyse ``measure`` by ``position`` and count conditions per position.

    Positions are sorted numerically when they are numbers and shown as "1st", "2nd"...
    The balance table counts only participants complete on every position; its rows follow
    ``condition_order`` (default: first appearance in the data).
    """
    if position not in data.columns:
        raise AnalysisInputError(
            f"column {position!r} (the trial position) is not in the data; the columns are: "
            + ", ".join(map(str, data.columns))
        )
    positions = _sorted_levels(data[position].dropna())
    names = {p: ordinal(int(float(p))) if _is_integer(p) else p for p in positions}
    frame = data.copy()
    frame[position] = frame[position].map(lambda v: v if pd.isna(v) else names[_text(v)])
    levels = [names[p] for p in positions]
    analysis = analyse_measure(
        frame,
        measure,
        position,
        subject,
        conditions=levels,
        expected_subjects=expected_subjects,
        correction=correction,
        alpha=alpha,
        noun="trial positions",
    )
    clean, _, _ = complete_cases(frame, measure.column, position, subject, conditions=levels)
    rows = frame[frame[subject].map(_text).isin(set(clean["subject"]))]
    balance = pd.crosstab(rows[condition].map(_text), rows[position])
    seen = list(condition_order or dict.fromkeys(frame[condition].dropna().map(_text)))
    balance = balance.reindex(index=seen, columns=levels, fill_value=0)
    balance.index.name = condition
    counts = balance.to_numpy()
    balanced = counts.size > 0 and bool((counts == counts.flat[0]).all())
    return OrderCheck(analysis=analysis, balance=balance, balanced=balanced)


def _text(value: object) -> str:
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value)


def _is_integer(value: str) -> bool:
    try:
        return float(value).is_integer()
    except ValueError:
        return False


def _sorted_levels(values: pd.Series) -> list[str]:
    levels = list(dict.fromkeys(values.map(_text)))
    if all(_is_integer(v) for v in levels):
        return sorted(levels, key=float)
    return sorted(levels)

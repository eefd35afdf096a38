"""Which participants enter a repeated-measures analysis, and why the others do not.

A one-way repeated-measures ANOVA needs exactly one value per participant and condition.
pingouin silently drops a participant with a missing cell (listwise deletion); here every
participant who cannot enter is listed with the reason, before pingouin sees the data.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Literal

import pandas as pd

Duplicates = Literal["exclude", "mean"]


class AnalysisInputError(ValueError):
    """The data cannot be analysed as asked (a missing column, fewer than two conditions...)."""


@dataclass(frozen=True)
class Exclusion:
    """A participant left out of one measure's analysis, and why."""

    subject: str
    reason: str


def _describe(value: object) -> str:
    text = str(value)
    return text if len(text) <= 20 else text[:17] + "..."


def complete_cases(
    data: pd.DataFrame,
    dv: str,
    within: str,
    subject: str,
    *,
    conditions: Sequence[str] | None = None,
    expected_subjects: Iterable[object] | None = None,
    duplicates: Duplicates = "exclude",
) -> tuple[pd.DataFrame, list[str], list[Exclusion]]:
    """Split long-format data into complete participants and listed exclusions.

    Returns ``(clean, conditions, exclusions)``: ``clean`` has columns ``subject``,
    ``within`` and ``dv`` (float), one row per included participant and condition, with the
    subject and condition as strings; ``conditions`` in the given order or, by default,
    in order of first appearance. A participant is excluded for a condition with no row,
    more than one row, an empty value or a non-numeric value; every reason is kept.
    ``expected_subjects`` names participants that should be there (e.g. all enrolled in a
    study): one with no row at all, or only empty values, is listed as "no data".

    ``duplicates="mean"`` averages several rows of one participant and condition instead
    of excluding the participant (pingouin's own behaviour, right for data with a further
    factor the analysis collapses over); empty values among them are skipped, as pandas'
    mean does, but a non-numeric value still excludes.
    """
    for column in (dv, within, subject):
        if column not in data.columns:
            raise AnalysisInputError(
                f"column {column!r} is not in the data; the columns are: "
                + ", ".join(map(str, data.columns))
            )
    frame = data[[subject, within, dv]].copy()
    exclusions: list[Exclusion] = []

    no_id = frame[subject].isna() | frame[within].isna()
    for index in frame.index[no_id]:
        what = "subject" if pd.isna(frame.at[index, subject]) else within
        exclusions.append(Exclusion(f"(row {index})", f"row has no {what}"))
    frame = frame[~no_id]
    frame[subject] = frame[subject].map(_as_id)
    frame[within] = frame[within].map(_as_id)

    if conditions is None:
        conditions = list(dict.fromkeys(frame[within]))
    conditions = [str(c) for c in conditions]
    if len(conditions) < 2:
        raise AnalysisInputError(
            f"a repeated-measures ANOVA needs at least two levels of {within!r}; found "
            + (", ".join(conditions) or "none")
        )
    frame = frame[frame[within].isin(conditions)]
    frame["_value"] = pd.to_numeric(frame[dv], errors="coerce")

    subjects = list(dict.fromkeys(frame[subject]))
    for expected in expected_subjects or ():
        if _as_id(expected) not in subjects:
            exclusions.append(Exclusion(_as_id(expected), "no data"))

    keep: list[str] = []
    for sid, rows in frame.groupby(subject, sort=False):
        reasons = [
            reason
            for condition in conditions
            if (reason := _cell_problem(rows[rows[within] == condition], dv, condition, duplicates))
        ]
        if len(reasons) == len(conditions) and all(_is_absent(r) for r in reasons):
            exclusions.append(Exclusion(str(sid), "no data"))
        elif reasons:
            exclusions.append(Exclusion(str(sid), "; ".join(reasons)))
        else:
            keep.append(str(sid))

    clean = frame[frame[subject].isin(keep)]
    clean = (
        clean.groupby([subject, within], sort=False)["_value"]
        .mean()
        .reset_index()
        .set_axis(["subject", "within", "dv"], axis=1)
    )
    clean["dv"] = clean["dv"].astype(float)
    return clean, conditions, exclusions


def _is_absent(reason: str) -> bool:
    return reason.startswith(("no value for", "empty value for"))


def _cell_problem(cell: pd.DataFrame, dv: str, condition: str, duplicates: Duplicates) -> str:
    """Why one participant's rows for one condition cannot enter, or "" when they can."""
    if len(cell) == 0:
        return f"no value for {condition}"
    if len(cell) > 1 and duplicates == "exclude":
        return f"{len(cell)} values for {condition} (one expected)"
    bad = cell[cell[dv].notna() & cell["_value"].isna()]
    if len(bad):
        return f"non-numeric value {_describe(bad[dv].iloc[0])!r} for {condition}"
    if cell["_value"].isna().all():
        return f"empty value for {condition}"
    return ""


def _as_id(value: object) -> str:
    """A subject or condition as text; 3.0 read from a CSV becomes "3"."""
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value)

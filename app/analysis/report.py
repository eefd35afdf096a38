"""A whole analysis (several measures, their order checks) and its statistics table.

``analyse`` is the entry point the command line and the study page share; a ``Report``
turns into one tidy statistics table (``statistics_frame``, written as the statistics
CSV): one row per descriptive, omnibus test, post-hoc pair and exclusion, with ``analysis``
= "condition" or "order" and ``kind`` = "descriptive" | "anova" | "posthoc" | "excluded".
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import pandas as pd

from app.analysis.complete_cases import Duplicates
from app.analysis.order_check import OrderCheck, order_check
from app.analysis.repeated_measures import Correction, MeasureAnalysis, analyse_measure
from app.analysis.sentences import bullet, describe
from app.contracts.measures import Measure

STAT_COLUMNS = [
    "analysis", "measure", "label", "kind", "factor", "condition", "subject", "a", "b", "n",
    "mean", "sd", "sem", "mean_a", "mean_b", "F", "df1", "df2", "p_unc", "eps", "df1_gg",
    "df2_gg", "p_gg", "mauchly_w", "mauchly_chi2", "mauchly_p", "corrected", "p", "ng2",
    "np2", "t", "dof", "p_corr", "correction", "hedges", "reason", "sentence",
]  # fmt: skip


@dataclass(frozen=True)
class LeftOut:
    """A participant left out of one or more measures, and why, in one of three kinds.

    why: "below catch accuracy" (out of every measure), "evaluation pending" (out of the
    final policy's metrics only, until the evaluation of a done trial ends) or
    "incomplete" (a trial or rating missing); detail: the particulars; measures: the keys
    of the measures the participant is out of.
    """

    subject: str
    why: str
    detail: str
    measures: tuple[str, ...]


@dataclass
class Report:
    """The analysis of one data set: one MeasureAnalysis per measure, optional order checks.

    left_out / pending_evaluations: a study's participants left out (``LeftOut``) and how
    many final evaluations of its done trials were still running (set by
    ``app.analysis.study_data.analyse_study``).
    """

    analyses: list[MeasureAnalysis]
    order_checks: list[OrderCheck] = field(default_factory=list)
    title: str = ""
    left_out: list[LeftOut] = field(default_factory=list)
    pending_evaluations: int = 0

    def sentences(self) -> list[str]:
        """One appendix-style bullet per measure."""
        return [bullet(a) for a in self.analyses]

    def statistics_frame(self) -> pd.DataFrame:
        """Every statistic of the report as one tidy table (the statistics CSV)."""
        rows: list[dict] = []
        for analysis in self.analyses:
            rows += _rows(analysis, "condition")
        for check in self.order_checks:
            rows += _rows(check.analysis, "order")
        return pd.DataFrame(rows, columns=STAT_COLUMNS)


def _rows(result: MeasureAnalysis, analysis: str) -> list[dict]:
    base = {
        "analysis": analysis,
        "measure": result.measure.key,
        "label": result.measure.label,
        "factor": result.factor,
    }
    rows = [
        {**base, "kind": "descriptive", "condition": result.label(s.condition), "n": s.n,
         "mean": s.mean, "sd": s.sd, "sem": s.sem}
        for s in result.summaries
    ]  # fmt: skip
    anova = result.anova
    row = {**base, "kind": "anova", "n": result.n_subjects, "sentence": describe(result),
           "reason": result.note, "correction": result.correction}  # fmt: skip
    if anova is not None:
        row.update(
            F=anova.f, df1=anova.df1, df2=anova.df2, p_unc=anova.p_unc, eps=anova.eps,
            df1_gg=anova.df1_gg, df2_gg=anova.df2_gg, p_gg=anova.p_gg,
            mauchly_w=anova.mauchly_w, mauchly_chi2=anova.mauchly_chi2,
            mauchly_p=anova.mauchly_p, corrected=anova.corrected, p=anova.p, ng2=anova.ng2,
            np2=anova.np2,
        )  # fmt: skip
    rows.append(row)
    rows += [
        {**base, "kind": "posthoc", "a": result.label(p.a), "b": result.label(p.b),
         "n": result.n_subjects, "mean_a": p.mean_a, "mean_b": p.mean_b, "t": p.t,
         "dof": p.dof, "p_unc": p.p_unc, "p_corr": p.p_corr, "correction": result.correction,
         "hedges": p.hedges}
        for p in result.pairwise
    ]  # fmt: skip
    rows += [
        {**base, "kind": "excluded", "subject": e.subject, "reason": e.reason}
        for e in result.exclusions
    ]
    return rows


def analyse(
    data: pd.DataFrame,
    measures: Sequence[Measure],
    within: str,
    subject: str,
    *,
    position: str | None = None,
    conditions: Sequence[str] | None = None,
    expected_subjects: Iterable[object] | None = None,
    correction: Correction = "holm",
    alpha: float = 0.05,
    noun: str = "algorithms",
    labels: dict[str, str] | None = None,
    title: str = "",
    duplicates: Duplicates = "exclude",
) -> Report:
    """Analyse every measure of long-format ``data`` across ``within``; with ``position``, add order checks."""
    expected = list(expected_subjects) if expected_subjects is not None else None
    analyses = [
        analyse_measure(
            data,
            m,
            within,
            subject,
            conditions=conditions,
            expected_subjects=expected,
            correction=correction,
            alpha=alpha,
            noun=noun,
            labels=labels,
            duplicates=duplicates,
        )
        for m in measures
    ]
    checks = []
    if position is not None:
        checks = [
            order_check(
                data,
                m,
                position,
                subject,
                within,
                expected_subjects=expected,
                correction=correction,
                alpha=alpha,
                condition_order=conditions,
            )
            for m in measures
        ]
    return Report(analyses=analyses, order_checks=checks, title=title)

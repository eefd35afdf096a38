"""One-way repeated-measures ANOVA with paired post-hoc tests, on pingouin (appendix 4.2/4.4).

Per measure: pingouin's ``rm_anova`` (F, df, uncorrected p, generalised and partial eta
squared, Mauchly's sphericity test and the Greenhouse–Geisser epsilon) and
``pairwise_tests`` (paired t-tests, Holm-corrected by default). When Mauchly's test rejects
sphericity (p < .05) the reported F test is the Greenhouse–Geisser corrected one
(df × epsilon, p_GG). Mauchly's test is only run when there are at least as many
participants as conditions (with fewer the covariance of the differences is singular):
then the uncorrected test is reported and a note says sphericity was not tested.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import pandas as pd
import pingouin as pg

from app.analysis.complete_cases import AnalysisInputError, Duplicates, Exclusion, complete_cases
from app.contracts.measures import Measure

Correction = Literal["holm", "bonferroni", "none"]
MARGINAL = 0.10
"""Post-hoc pairs with alpha <= p < MARGINAL are called "marginally" better, as the appendix does."""


@dataclass(frozen=True)
class ConditionSummary:
    """Mean, standard deviation and standard error of one condition over the included participants."""

    condition: str
    n: int
    mean: float
    sd: float
    sem: float


@dataclass(frozen=True)
class AnovaResult:
    """The omnibus test of one measure.

    df1/df2/p_unc are the uncorrected test; eps, df1_gg, df2_gg, p_gg the Greenhouse–Geisser
    corrected one; mauchly_w/chi2/p the sphericity test (NaN when it was not testable);
    ``corrected`` says which of the two is reported (``df1_reported``, ``p``).
    """

    f: float
    df1: float
    df2: float
    p_unc: float
    ng2: float
    np2: float
    eps: float
    p_gg: float
    mauchly_w: float
    mauchly_chi2: float
    mauchly_p: float
    sphericity_tested: bool
    corrected: bool

    @property
    def df1_gg(self) -> float:
        return self.df1 * self.eps

    @property
    def df2_gg(self) -> float:
        return self.df2 * self.eps

    @property
    def df1_reported(self) -> float:
        return self.df1_gg if self.corrected else self.df1

    @property
    def df2_reported(self) -> float:
        return self.df2_gg if self.corrected else self.df2

    @property
    def p(self) -> float:
        """The p value the report uses: Greenhouse–Geisser corrected when sphericity was rejected."""
        return self.p_gg if self.corrected else self.p_unc


@dataclass(frozen=True)
class PairwiseResult:
    """One paired t-test between two conditions, with the corrected p."""

    a: str
    b: str
    mean_a: float
    mean_b: float
    t: float
    dof: float
    p_unc: float
    p_corr: float
    hedges: float


@dataclass
class MeasureAnalysis:
    """Everything the report says about one measure: descriptives, omnibus test, post-hoc, exclusions."""

    measure: Measure
    factor: str
    conditions: list[str]
    n_subjects: int
    summaries: list[ConditionSummary]
    anova: AnovaResult | None
    pairwise: list[PairwiseResult]
    exclusions: list[Exclusion]
    correction: Correction
    alpha: float
    noun: str = "algorithms"
    note: str = ""
    labels: dict[str, str] = field(default_factory=dict)
    values: dict[str, list[float]] = field(default_factory=dict)
    """The included participants' values per condition (for charts)."""

    def label(self, condition: str) -> str:
        """The display name of a condition (``labels`` or the condition itself)."""
        return self.labels.get(condition, condition)

    @property
    def significant(self) -> bool:
        return self.anova is not None and self.anova.p < self.alpha


def analyse_measure(
    data: pd.DataFrame,
    measure: Measure,
    within: str,
    subject: str,
    *,
    conditions: Sequence[str] | None = None,
    expected_subjects: Iterable[object] | None = None,
    correction: Correction = "holm",
    alpha: float = 0.05,
    noun: str = "algorithms",
    labels: dict[str, str] | None = None,
    duplicates: Duplicates = "exclude",
) -> MeasureAnalysis:
    """Run the repeated-measures ANOVA and post-hoc tests of ``measure.column`` across ``within``.

    ``data`` is long format (one row per participant and condition). Participants without
    exactly one numeric value per condition are excluded and listed (see complete_cases).
    With fewer than two complete participants, or no variance within participants, the
    result has ``anova=None`` and a ``note`` saying why.
    """
    if correction not in ("holm", "bonferroni", "none"):
        raise AnalysisInputError(f"correction must be holm, bonferroni or none, not {correction!r}")
    clean, conditions, exclusions = complete_cases(
        data,
        measure.column,
        within,
        subject,
        conditions=conditions,
        expected_subjects=expected_subjects,
        duplicates=duplicates,
    )
    n = clean["subject"].nunique()
    result = MeasureAnalysis(
        measure=measure,
        factor=within,
        conditions=conditions,
        n_subjects=n,
        summaries=_summaries(clean, conditions),
        anova=None,
        pairwise=[],
        exclusions=exclusions,
        correction=correction,
        alpha=alpha,
        noun=noun,
        labels=dict(labels or {}),
        values={
            c: clean.loc[clean["within"] == c, "dv"].astype(float).tolist() for c in conditions
        },
    )
    if n < 2:
        result.note = (
            f"not enough complete participants for a repeated-measures ANOVA: {n} of the "
            f"at least 2 needed ({2 - n} more)"
        )
        return result
    wide = clean.pivot(index="subject", columns="within", values="dv")[conditions]
    if _no_error_variance(wide):
        result.note = (
            "no error variance: every participant shows the same differences between "
            "conditions, so F is undefined"
        )
        return result
    result.anova = _omnibus(clean, len(conditions), n)
    if not result.anova.sphericity_tested:
        missing = len(conditions) - n
        result.note = (
            f"sphericity not tested: Mauchly's test needs at least as many complete "
            f"participants as conditions ({len(conditions)}); there are {n}, "
            f"{missing} more needed; the F test is reported uncorrected"
        )
    result.pairwise = _pairwise(clean, wide, conditions, correction)
    untested = [p for p in result.pairwise if not math.isfinite(p.p_unc)]
    if untested:  # a paired t-test of differences without variance has no p (0/0)
        result.pairwise = [p for p in result.pairwise if math.isfinite(p.p_unc)]
        pairs = ", ".join(f"{result.label(p.a)} vs {result.label(p.b)}" for p in untested)
        result.note = "; ".join(
            filter(
                None,
                [
                    result.note,
                    f"post-hoc {pairs} not tested: every participant shows the same "
                    f"difference, so t is undefined (more participants needed)",
                ],
            )
        )
    return result


def _no_error_variance(wide: pd.DataFrame) -> bool:
    """Whether the subject x condition residuals are all zero (F would be 0/0 or x/0)."""
    residual = wide.sub(wide.mean(axis=1), axis=0).sub(wide.mean(axis=0), axis=1)
    residual = residual + float(wide.to_numpy().mean())
    return float(residual.abs().to_numpy().max()) < 1e-12


def _summaries(clean: pd.DataFrame, conditions: list[str]) -> list[ConditionSummary]:
    out = []
    for condition in conditions:
        values = clean.loc[clean["within"] == condition, "dv"]
        count = int(values.count())
        sd = float(values.std(ddof=1)) if count > 1 else math.nan
        out.append(
            ConditionSummary(
                condition=condition,
                n=count,
                mean=float(values.mean()) if count else math.nan,
                sd=sd,
                sem=sd / math.sqrt(count) if count > 1 else math.nan,
            )
        )
    return out


def _omnibus(clean: pd.DataFrame, k: int, n: int) -> AnovaResult:
    # Mauchly's test (and pingouin's correction=True, which runs it) divides by zero with
    # fewer participants than conditions (n = 2, k = 3 raises): run it only where it is
    # defined, and take the Greenhouse-Geisser epsilon on its own otherwise.
    tested = k > 2 and n >= k
    kwargs = dict(data=clean, dv="dv", within="within", subject="subject", detailed=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        table = pg.rm_anova(correction=tested, effsize="ng2", **kwargs).iloc[0]
        np2 = float(pg.rm_anova(correction=False, effsize="np2", **kwargs).iloc[0]["np2"])
        sphericity = (
            pg.sphericity(clean, dv="dv", within="within", subject="subject") if tested else None
        )
        eps = (
            float(table.get("eps", 1.0))
            if tested or k <= 2
            else float(pg.epsilon(clean, dv="dv", within="within", subject="subject"))
        )
    p_unc = float(table["p_unc"])
    p_gg = float(table.get("p_GG_corr", p_unc)) if tested else p_unc
    mauchly_p = float(sphericity.pval) if sphericity is not None else math.nan
    return AnovaResult(
        f=float(table["F"]),
        df1=float(table["DF"]),
        df2=float((k - 1) * (n - 1)),
        p_unc=p_unc,
        ng2=float(table["ng2"]),
        np2=np2,
        eps=eps,
        p_gg=p_gg,
        mauchly_w=float(sphericity.W) if sphericity is not None else math.nan,
        mauchly_chi2=float(sphericity.chi2) if sphericity is not None else math.nan,
        mauchly_p=mauchly_p,
        sphericity_tested=tested,
        corrected=tested and mauchly_p < 0.05,
    )


def _pairwise(
    clean: pd.DataFrame, wide: pd.DataFrame, conditions: list[str], correction: Correction
) -> list[PairwiseResult]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        table = pg.pairwise_tests(
            data=clean,
            dv="dv",
            within="within",
            subject="subject",
            padjust=correction,
            effsize="hedges",
        )
    rank = {c: i for i, c in enumerate(conditions)}
    out = []
    for _, row in table.iterrows():
        a, b = str(row["A"]), str(row["B"])
        sign = 1.0
        if rank[a] > rank[b]:
            a, b, sign = b, a, -1.0
        p_unc = float(row["p_unc"])
        out.append(
            PairwiseResult(
                a=a,
                b=b,
                mean_a=float(wide[a].mean()),
                mean_b=float(wide[b].mean()),
                t=sign * float(row["T"]),
                dof=float(row["dof"]),
                p_unc=p_unc,
                p_corr=float(row["p_corr"]) if "p_corr" in row else p_unc,
                hedges=sign * float(row["hedges"]),
            )
        )
    out.sort(key=lambda r: (rank[r.a], rank[r.b]))
    return out

"""APA p formatting and the appendix-style sentences (appendix 4.2 and 4.4)."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from app.analysis.complete_cases import Exclusion
from app.analysis.pformat import format_df, format_f, format_p, ordinal
from app.analysis.repeated_measures import (
    AnovaResult,
    ConditionSummary,
    MeasureAnalysis,
    PairwiseResult,
    analyse_measure,
)
from app.analysis.sentences import bullet, describe
from app.contracts.measures import (
    EXPERIENCE,
    INTELLIGENCE,
    NO_FEEDBACK_COUNT,
    REWARD_MATCH,
    TRAINING_TIME,
    measure_for,
)

EF = ["EF-25%", "EF-50%", "DREF"]


@pytest.mark.parametrize(
    ("p", "text"),
    [
        (0.0004, "p < .001"),
        (0.000001, "p < .001"),
        (0.001, "p = .001"),
        (0.0072, "p = .007"),
        (0.0475, "p = .048"),
        (0.178, "p = .178"),
        (0.5, "p = .500"),
        (0.9994, "p = .999"),
        (0.9996, "p > .999"),
        (1.0, "p > .999"),
    ],
)
def test_format_p_is_apa(p: float, text: str) -> None:
    assert format_p(p) == text
    assert format_p(p, prefix=False) == text[2:].removeprefix("= ")


@pytest.mark.parametrize("bad", [-0.1, 1.5, math.nan])
def test_format_p_rejects_impossible_values(bad: float) -> None:
    with pytest.raises(ValueError, match="must lie in"):
        format_p(bad)


def test_f_and_df_formatting() -> None:
    assert format_f(21.6213, 2, 10) == "F(2, 10) = 21.62"
    assert format_f(3.7938, 1.5985, 11.1897) == "F(1.60, 11.19) = 3.79"
    assert format_df(10.0) == "10"
    assert [ordinal(i) for i in (1, 2, 3, 4, 11, 12, 13, 21, 22)] == [
        "1st", "2nd", "3rd", "4th", "11th", "12th", "13th", "21st", "22nd",
    ]  # fmt: skip


def _result(
    measure, conditions, means, f, p, pairs, noun="algorithms", corrected=False, labels=None
) -> MeasureAnalysis:
    """A MeasureAnalysis with given statistics, to check the words alone."""
    anova = AnovaResult(
        f=f, df1=2, df2=10, p_unc=p, ng2=0.3, np2=0.5, eps=0.8 if corrected else 1.0,
        p_gg=p, mauchly_w=0.5, mauchly_chi2=3.0, mauchly_p=0.01 if corrected else 0.5,
        sphericity_tested=True, corrected=corrected,
    )  # fmt: skip
    pairwise = [
        PairwiseResult(
            a=a,
            b=b,
            mean_a=means[a],
            mean_b=means[b],
            t=1.0,
            dof=5,
            p_unc=pc / 2,
            p_corr=pc,
            hedges=0.5,
        )  # fmt: skip
        for a, b, pc in pairs
    ]
    summaries = [ConditionSummary(c, 6, means[c], 1.0, 0.4) for c in conditions]
    return MeasureAnalysis(
        measure=measure, factor="condition", conditions=list(conditions), n_subjects=6,
        summaries=summaries, anova=anova, pairwise=pairwise, exclusions=[], correction="holm",
        alpha=0.05, noun=noun, labels=labels or {},
    )  # fmt: skip


def test_reaching_training_time_sentence_as_in_appendix() -> None:
    means = {"EF-25%": 300.0, "EF-50%": 420.0, "DREF": 200.0}
    pairs = [("EF-25%", "EF-50%", 0.2), ("EF-25%", "DREF", 0.3), ("EF-50%", "DREF", 0.0004)]
    result = _result(TRAINING_TIME, EF, means, 21.62, 0.00031, pairs)
    assert bullet(result) == (
        "Total training time (T): There is a significant difference between three "
        "algorithms (F(2, 10) = 21.62, p < .001). DREF leads to significantly less "
        "training time than EF-50% (p < .001)."
    )


def test_nfc_sentence_joins_two_pairs() -> None:
    means = {"EF-25%": 6.0, "EF-50%": 7.0, "DREF": 1.0}
    pairs = [("EF-25%", "EF-50%", 0.6), ("EF-25%", "DREF", 0.027), ("EF-50%", "DREF", 0.019)]
    result = _result(NO_FEEDBACK_COUNT, EF, means, 8.52, 0.007, pairs)
    assert describe(result) == (
        "There is a significant difference between three algorithms (F(2, 10) = 8.52, "
        "p = .007). DREF leads to significantly fewer \u201cno feedback\u201d responses "
        "than EF-25% (p = .027) and EF-50% (p = .019)."
    )


def test_marginal_pair_and_higher_is_better() -> None:
    means = {"EF-25%": 2.5, "EF-50%": 3.0, "DREF": 4.2}
    pairs = [("EF-25%", "EF-50%", 0.4), ("EF-25%", "DREF", 0.012), ("EF-50%", "DREF", 0.058)]
    result = _result(INTELLIGENCE, EF, means, 9.12, 0.006, pairs)
    assert describe(result).endswith(
        "DREF is significantly better than EF-25% (p = .012) and marginally better than "
        "EF-50% (p = .058)."
    )


def test_two_winners_second_says_also_and_labels_are_used() -> None:
    conditions = ["random_fragment", "DRPL-SS", "DRPL"]
    means = {"random_fragment": 2.0, "DRPL-SS": 4.0, "DRPL": 4.3}
    pairs = [
        ("random_fragment", "DRPL-SS", 0.0002),
        ("random_fragment", "DRPL", 0.001),
        ("DRPL-SS", "DRPL", 0.7),
    ]
    result = _result(
        REWARD_MATCH, conditions, means, 30.45, 0.00001, pairs,
        labels={"random_fragment": "random fragment"},
    )  # fmt: skip
    assert describe(result) == (
        "There is a significant difference between three algorithms (F(2, 10) = 30.45, "
        "p < .001). DRPL is significantly better than random fragment (p = .001). "
        "DRPL-SS is also significantly better than random fragment (p < .001)."
    )


def test_not_significant_uses_among_and_no_posthoc() -> None:
    means = {"EF-25%": 3.0, "EF-50%": 3.2, "DREF": 3.6}
    pairs = [("EF-25%", "DREF", 0.03)]  # a post-hoc p alone does not make a sentence
    result = _result(EXPERIENCE, EF, means, 2.06, 0.178, pairs)
    assert bullet(result) == (
        "Overall experience (E): There is no significant difference among three "
        "algorithms (F(2, 10) = 2.06, p = .178)."
    )


def test_corrected_and_no_pair_sentences() -> None:
    means = {"EF-25%": 3.0, "EF-50%": 3.2, "DREF": 3.6}
    pairs = [("EF-25%", "DREF", 0.2)]
    result = _result(EXPERIENCE, EF, means, 5.0, 0.03, pairs, corrected=True)
    assert describe(result) == (
        "There is a significant difference between three algorithms (F(1.60, 8.00) = 5.00, "
        "p = .030, Greenhouse\u2013Geisser corrected). No pairwise comparison is significant "
        "after Holm correction."
    )


def test_sentence_from_real_data_neutral_measure() -> None:
    rows = []
    for s, (a, b) in enumerate([(1, 5), (2, 6), (2, 7), (3, 6), (1, 6), (2, 8)]):
        rows += [{"s": s, "c": "slow", "speed": a}, {"s": s, "c": "fast", "speed": b}]
    result = analyse_measure(pd.DataFrame(rows), measure_for("speed"), "c", "s", noun="settings")
    text = describe(result)
    assert text.startswith("There is a significant difference between two settings (F(1, 5) = ")
    assert text.endswith("fast has significantly higher speed than slow (p < .001).")
    result.exclusions.append(Exclusion("x", "no data"))
    assert "x" not in describe(result)  # exclusions are listed in tables, not in the sentence

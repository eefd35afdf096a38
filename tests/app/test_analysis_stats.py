"""The repeated-measures ANOVA against published results, and explicit exclusions."""

from __future__ import annotations

import pandas as pd
import pingouin as pg
import pytest

from app.analysis.complete_cases import AnalysisInputError
from app.analysis.order_check import order_check
from app.analysis.repeated_measures import analyse_measure
from app.analysis.report import analyse
from app.contracts.measures import TRAINING_TIME, measure_for

# Field, A. (2009). Discovering Statistics Using SPSS (3rd ed.), ch. 13, the "Bushtucker
# trial": time to retch (s) of 8 celebrities after eating each of 4 animals. Published:
# Mauchly's W = .136, chi2(5) = 11.41, p = .047; Greenhouse-Geisser eps = .533;
# uncorrected F(3, 21) = 3.79, p = .026; corrected F(1.60, 11.19) = 3.79, p = .063.
BUSHTUCKER = {
    "stick insect": [8, 9, 6, 5, 8, 7, 10, 12],
    "kangaroo testicle": [7, 5, 2, 3, 4, 5, 2, 6],
    "fish eye": [1, 2, 3, 1, 5, 6, 7, 8],
    "witchetty grub": [6, 5, 8, 9, 8, 7, 2, 1],
}


def _long(wide: dict[str, list[float]], dv: str = "retch") -> pd.DataFrame:
    rows = [
        {"participant": f"c{i + 1}", "animal": animal, dv: value}
        for animal, values in wide.items()
        for i, value in enumerate(values)
    ]
    return pd.DataFrame(rows)


def test_textbook_bushtucker_matches_published_f_p_and_sphericity() -> None:
    result = analyse_measure(_long(BUSHTUCKER), measure_for("retch"), "animal", "participant")
    a = result.anova
    assert a is not None and result.n_subjects == 8 and not result.exclusions
    assert (a.df1, a.df2) == (3, 21)
    assert a.f == pytest.approx(3.79, abs=0.005)
    assert a.p_unc == pytest.approx(0.026, abs=0.0005)
    assert a.mauchly_w == pytest.approx(0.136, abs=0.0005)
    assert a.mauchly_chi2 == pytest.approx(11.41, abs=0.005)
    assert a.mauchly_p == pytest.approx(0.047, abs=0.0005)
    assert a.eps == pytest.approx(0.533, abs=0.0005)
    # Sphericity is rejected, so the reported test is the Greenhouse-Geisser one.
    assert a.corrected
    assert (round(a.df1_reported, 2), round(a.df2_reported, 2)) == (1.60, 11.19)
    assert a.p == pytest.approx(0.063, abs=0.0005)
    assert not result.significant


def test_pingouin_documented_example_with_missing_participants_listed() -> None:
    # pingouin's rm_anova docstring: rm_anova(read_dataset("rm_anova_wide")) gives
    # ddof1 = 3, ddof2 = 24, F = 5.200652, p_unc = 0.006557, ng2 = 0.346392, eps = 0.694329.
    # Three of its 12 participants have an empty cell; pingouin drops them silently.
    wide = pg.read_dataset("rm_anova_wide")
    data = wide.reset_index(names="subject").melt(
        id_vars="subject", var_name="time", value_name="score"
    )
    result = analyse_measure(data, measure_for("score"), "time", "subject")
    a = result.anova
    assert a is not None
    assert (a.df1, a.df2) == (3, 24)
    assert a.f == pytest.approx(5.20, abs=0.005) and a.p_unc == pytest.approx(0.0066, abs=0.00005)
    assert a.ng2 == pytest.approx(0.3464, abs=0.00005) and a.eps == pytest.approx(
        0.6943, abs=0.00005
    )
    assert result.n_subjects == 9
    missing = {e.subject: e.reason for e in result.exclusions}
    assert set(missing) == set(map(str, wide.index[wide.isna().any(axis=1)]))
    assert all(reason.startswith("empty value for") for reason in missing.values())
    assert all(s.n == 9 for s in result.summaries)


def test_pingouin_documented_long_example_averages_only_when_asked() -> None:
    # pingouin's docstring: rm_anova(dv="DesireToKill", within="Disgustingness", ...,
    # effsize="np2") gives DF 1 / 92, F = 12.044, p_unc = 0.001, np2 = 0.116; pingouin
    # averages over the second factor (Frighteningness).
    data = pg.read_dataset("rm_anova")
    measure = measure_for("DesireToKill")
    strict = analyse_measure(data, measure, "Disgustingness", "Subject")
    assert strict.anova is None and len(strict.exclusions) == 93
    assert "2 values for High (one expected)" in strict.exclusions[0].reason
    averaged = analyse_measure(data, measure, "Disgustingness", "Subject", duplicates="mean")
    a = averaged.anova
    assert a is not None and (a.df1, a.df2) == (1, 92)
    assert (
        a.f == pytest.approx(12.044, abs=0.0005)
        and a.p_unc == pytest.approx(0.001, abs=0.0005)
        and a.np2 == pytest.approx(0.116, abs=0.0005)
    )
    assert not a.corrected and not a.sphericity_tested


def test_posthoc_holm_and_bonferroni_are_pingouins_paired_tests() -> None:
    data = _long(BUSHTUCKER)
    holm = analyse_measure(data, measure_for("retch"), "animal", "participant")
    bonf = analyse_measure(
        data, measure_for("retch"), "animal", "participant", correction="bonferroni"
    )
    assert len(holm.pairwise) == 6
    first = holm.pairwise[0]
    assert (first.a, first.b) == ("stick insect", "kangaroo testicle")
    expected = pg.ttest(BUSHTUCKER["stick insect"], BUSHTUCKER["kangaroo testicle"], paired=True)
    assert first.t == pytest.approx(float(expected["T"].iloc[0]))
    assert first.p_unc == pytest.approx(float(expected["p_val"].iloc[0]))
    for h, b in zip(holm.pairwise, bonf.pairwise, strict=True):
        assert b.p_corr == pytest.approx(min(1.0, 6 * b.p_unc))
        assert h.p_unc <= h.p_corr <= b.p_corr


def test_missing_and_broken_participants_are_listed_with_why() -> None:
    data = _long({k: v[:6] for k, v in BUSHTUCKER.items()}, dv="T")
    extra = pd.DataFrame(
        [
            {"participant": "late", "animal": "stick insect", "T": 4},  # did one trial only
            {"participant": "twice", "animal": "stick insect", "T": 4},
            {"participant": "twice", "animal": "stick insect", "T": 5},
            {"participant": "twice", "animal": "kangaroo testicle", "T": "n/a"},
            {"participant": "twice", "animal": "fish eye", "T": 1},
            {"participant": "twice", "animal": "witchetty grub", "T": 2},
        ]
    )
    data = pd.concat([data, extra], ignore_index=True)
    enrolled = [*data["participant"].unique(), "never-came"]
    result = analyse_measure(
        data, TRAINING_TIME, "animal", "participant", expected_subjects=enrolled
    )
    reasons = {e.subject: e.reason for e in result.exclusions}
    assert reasons["never-came"] == "no data"
    assert reasons["late"] == (
        "no value for kangaroo testicle; no value for fish eye; no value for witchetty grub"
    )
    assert reasons["twice"] == (
        "2 values for stick insect (one expected); non-numeric value 'n/a' for kangaroo testicle"
    )
    assert result.n_subjects == 6 and result.anova is not None
    assert result.anova.df2 == 3 * 5
    # The statistics table carries the exclusions too.
    table = analyse(data, [TRAINING_TIME], "animal", "participant").statistics_frame()
    assert set(table.loc[table["kind"] == "excluded", "subject"]) == {"late", "twice"}


def test_degenerate_data_gives_a_note_not_a_crash() -> None:
    flat = pd.DataFrame(
        {"participant": [1, 1, 2, 2, 3, 3], "cond": list("ababab"), "E": [3, 3, 4, 4, 2, 2]}
    )
    result = analyse_measure(flat, measure_for("E"), "cond", "participant")
    assert result.anova is None and "no error variance" in result.note
    one = analyse_measure(flat[flat.participant == 1], measure_for("E"), "cond", "participant")
    assert one.anova is None and "at least 2" in one.note
    with pytest.raises(AnalysisInputError, match="'missing' is not in the data"):
        analyse_measure(flat, measure_for("missing"), "cond", "participant")
    with pytest.raises(AnalysisInputError, match="at least two levels"):
        analyse_measure(flat[flat.cond == "a"], measure_for("E"), "cond", "participant")


def _orders_data(position_effect: float) -> pd.DataFrame:
    """Six participants in the appendix's six orders; T rises by position_effect per position."""
    orders = [
        ("DREF", "EF-50%", "EF-25%"),
        ("DREF", "EF-25%", "EF-50%"),
        ("EF-50%", "DREF", "EF-25%"),
        ("EF-50%", "EF-25%", "DREF"),
        ("EF-25%", "DREF", "EF-50%"),
        ("EF-25%", "EF-50%", "DREF"),
    ]
    base = {"DREF": 100.0, "EF-50%": 130.0, "EF-25%": 120.0}
    noise = [3, -2, 5, -4, 1, 0, -3, 2, 4, -1, 0, 2, -5, 3, 1, 2, -2, 0]
    rows = []
    for i, order in enumerate(orders):
        for pos, cond in enumerate(order, start=1):
            t = base[cond] + position_effect * pos + noise[3 * i + pos - 1]
            rows.append({"participant": i, "condition": cond, "position": pos, "T": t})
    return pd.DataFrame(rows)


def test_order_check_finds_a_position_effect_and_balanced_orders() -> None:
    check = order_check(_orders_data(30.0), TRAINING_TIME, "position", "participant", "condition")
    assert check.balanced
    assert list(check.balance.columns) == ["1st", "2nd", "3rd"]
    assert (check.balance.to_numpy() == 2).all()
    assert check.analysis.significant
    assert check.analysis.conditions == ["1st", "2nd", "3rd"]
    # Lower T is better: the 1st position has the least time.
    assert check.analysis.pairwise[1].a == "1st" and check.analysis.pairwise[1].b == "3rd"
    assert check.analysis.pairwise[1].p_corr < 0.05

    calm = order_check(_orders_data(0.0), TRAINING_TIME, "position", "participant", "condition")
    assert not calm.analysis.significant

    unbalanced = _orders_data(0.0)
    unbalanced = unbalanced[unbalanced.participant < 4]
    check = order_check(unbalanced, TRAINING_TIME, "position", "participant", "condition")
    assert not check.balanced and "not balanced" in check.sentence()


def test_f_and_p_agree_with_statsmodels_anovarm() -> None:
    from statsmodels.stats.anova import AnovaRM

    data = _long(BUSHTUCKER)
    ours = analyse_measure(data, measure_for("retch"), "animal", "participant").anova
    theirs = AnovaRM(data, depvar="retch", subject="participant", within=["animal"]).fit()
    row = theirs.anova_table.iloc[0]
    assert ours is not None
    assert ours.f == pytest.approx(row["F Value"]) and ours.p_unc == pytest.approx(row["Pr > F"])
    assert (ours.df1, ours.df2) == (row["Num DF"], row["Den DF"])


def test_preference_study_measures_and_labels() -> None:
    from app.analysis.study_data import StudyData, analyse_study

    conditions = ["DRPL", "random_fragment", "DRPL-SS"]
    match = {"DRPL": 4, "random_fragment": 2, "DRPL-SS": 4}
    rows = []
    for p in range(6):
        for pos, c in enumerate(conditions[p % 3 :] + conditions[: p % 3], start=1):
            rows.append(
                {"participant": str(p + 1), "condition": c, "position": pos,
                 "E": 1 + (p + pos) % 5, "I": match[c] + (p * pos) % 2, "C": 3 + pos % 2}
            )  # fmt: skip
    data = StudyData(
        name="pref",
        guidance="preference",
        conditions=conditions,
        participants=[str(p + 1) for p in range(6)],
        table=pd.DataFrame(rows),
        context={},
    )
    report = analyse_study(data)
    assert [a.measure.label for a in report.analyses] == [
        "Overall experience", "Reward match", "Cognitive ease",
    ]  # fmt: skip
    reward = report.sentences()[1]
    assert reward.startswith("Reward match (I): There is a significant difference")
    assert "better than random fragment (p" in reward

"""The report sentences of appendix 4.2/4.4, one per measure.

"There is a significant difference between three algorithms (F(2, 10) = 21.62, p < .001).
DREF leads to significantly less training time than EF-50% (p < .001)." /
"There is no significant difference among three algorithms (F(2, 10) = 2.06, p = .178)."

Choices where the appendix is silent: significance uses the unrounded p against alpha
(.05); post-hoc pairs are only described when the omnibus test is significant (as in the
appendix), with their corrected p; a pair with alpha <= p < .10 is "marginally" better;
pairs are grouped by the condition named first (the better one, or the higher one for a
measure with no good direction), best group first, later groups with "also". A
Greenhouse–Geisser corrected test says so in the parentheses.
"""

from __future__ import annotations

from app.analysis.pformat import format_f, format_p, number_word
from app.analysis.repeated_measures import MARGINAL, MeasureAnalysis, PairwiseResult


def omnibus_sentence(result: MeasureAnalysis) -> str:
    """The first sentence: whether the conditions differ, with F(df1, df2) and p."""
    many = f"{number_word(len(result.conditions))} {result.noun}"
    anova = result.anova
    if anova is None:
        return f"No test among {many} is possible ({result.note})."
    stats = f"{format_f(anova.f, anova.df1_reported, anova.df2_reported, corrected=anova.corrected)}, {format_p(anova.p)}"
    if anova.corrected:
        stats += ", Greenhouse\u2013Geisser corrected"
    if result.significant:
        return f"There is a significant difference between {many} ({stats})."
    return f"There is no significant difference among {many} ({stats})."


def _winner_loser(result: MeasureAnalysis, pair: PairwiseResult) -> tuple[str, str] | None:
    if pair.mean_a == pair.mean_b:
        return None
    a_higher = pair.mean_a > pair.mean_b
    a_wins = a_higher if result.measure.winner_is_higher else not a_higher
    return (pair.a, pair.b) if a_wins else (pair.b, pair.a)


def _join(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def posthoc_sentences(result: MeasureAnalysis) -> list[str]:
    """The post-hoc sentences: which condition is significantly (or marginally) better than which."""
    if not result.significant:
        return []
    groups: dict[str, list[tuple[str, PairwiseResult]]] = {}
    for pair in result.pairwise:
        ordered = _winner_loser(result, pair)
        if ordered is None or pair.p_corr >= MARGINAL:
            continue
        groups.setdefault(ordered[0], []).append((ordered[1], pair))
    if not groups:
        return [f"No pairwise comparison is significant{_after(result)}."]
    means = {s.condition: s.mean for s in result.summaries}
    best_first = sorted(groups, key=means.__getitem__, reverse=result.measure.winner_is_higher)
    measure = result.measure
    out = []
    for index, winner in enumerate(best_first):
        losers = sorted(groups[winner], key=lambda lp: lp[1].p_corr >= result.alpha)
        parts = []
        for strength in ("significantly", "marginally"):
            names = [
                f"{result.label(loser)} ({format_p(pair.p_corr)})"
                for loser, pair in losers
                if (pair.p_corr < result.alpha) == (strength == "significantly")
            ]
            if names:
                parts.append(f"{strength} {measure.winner_phrase} than {_join(names)}")
        verb = measure.verb
        if index > 0:
            verb = f"{verb} also" if verb == "is" else f"also {verb}"
        out.append(f"{result.label(winner)} {verb} {' and '.join(parts)}.")
    return out


def _after(result: MeasureAnalysis) -> str:
    return (
        "" if result.correction == "none" else f" after {result.correction.capitalize()} correction"
    )


def describe(result: MeasureAnalysis) -> str:
    """The whole paragraph for one measure: the omnibus sentence and the post-hoc sentences."""
    return " ".join([omnibus_sentence(result), *posthoc_sentences(result)])


def bullet(result: MeasureAnalysis) -> str:
    """The appendix's bullet: "Total training time (T): There is ..."."""
    measure = result.measure
    head = measure.label if measure.key == measure.label else f"{measure.label} ({measure.key})"
    return f"{head}: {describe(result)}"

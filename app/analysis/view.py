"""A Report as plain strings and numbers for the study analysis page (templates/analysis.html)."""

from __future__ import annotations

from typing import Any

from app.analysis.chart import bar_chart_png, data_uri
from app.analysis.order_check import OrderCheck
from app.analysis.pformat import format_df, format_number, format_p
from app.analysis.repeated_measures import MeasureAnalysis
from app.analysis.report import Report
from app.analysis.sentences import describe


def _anova_row(result: MeasureAnalysis) -> dict[str, str] | None:
    a = result.anova
    if a is None:
        return None
    return {
        "F": f"{a.f:.2f}",
        "df": f"{format_df(a.df1_reported, corrected=a.corrected)}, "
        f"{format_df(a.df2_reported, corrected=a.corrected)}",
        "p": format_p(a.p, prefix=False),
        "p_unc": format_p(a.p_unc, prefix=False),
        "ng2": f"{a.ng2:.3f}",
        "np2": f"{a.np2:.3f}",
        "sphericity": (
            f"W = {a.mauchly_w:.3f}, \u03c7\u00b2 = {a.mauchly_chi2:.2f}, "
            f"{format_p(a.mauchly_p)}; \u03b5(GG) = {a.eps:.3f}"
            if a.sphericity_tested
            else "not tested"
        ),
        "corrected": "Greenhouse\u2013Geisser" if a.corrected else "none",
    }


def measure_view(result: MeasureAnalysis, chart: bool = True) -> dict[str, Any]:
    """One measure's block: sentence, chart, descriptives, tests, exclusions."""
    return {
        "key": result.measure.key,
        "label": result.measure.label,
        "source": result.measure.source,
        "sentence": describe(result),
        "significant": result.significant,
        "chart": data_uri(bar_chart_png(result)) if chart and result.n_subjects else "",
        "n": result.n_subjects,
        "note": result.note,
        "summaries": [
            {
                "condition": result.label(s.condition),
                "n": s.n,
                "mean": format_number(s.mean),
                "sd": format_number(s.sd),
                "sem": format_number(s.sem),
            }
            for s in result.summaries
        ],
        "anova": _anova_row(result),
        "pairs": [
            {
                "a": result.label(p.a),
                "b": result.label(p.b),
                "t": f"{p.t:.2f}",
                "dof": format_df(p.dof),
                "p_unc": format_p(p.p_unc, prefix=False),
                "p_corr": format_p(p.p_corr, prefix=False),
                "hedges": f"{p.hedges:.2f}",
            }
            for p in result.pairwise
        ],
        "correction": result.correction.capitalize(),
        "exclusions": [{"subject": e.subject, "reason": e.reason} for e in result.exclusions],
    }


def order_view(check: OrderCheck) -> dict[str, Any]:
    """One measure's order check: the position test and the balance table."""
    view = measure_view(check.analysis, chart=False)
    view["balanced"] = check.balanced
    view["balance_sentence"] = check.sentence()
    view["positions"] = [str(c) for c in check.balance.columns]
    view["balance"] = [
        {"condition": str(condition), "counts": [int(c) for c in counts]}
        for condition, counts in check.balance.iterrows()
    ]
    return view


def balance_groups(orders: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The distinct balance tables of the order checks, each with the measures it belongs to."""
    groups: list[dict[str, Any]] = []
    for order in orders:
        key = (order["positions"], order["balance"])
        for group in groups:
            if (group["positions"], group["balance"]) == key:
                group["measures"].append(order["label"])
                break
        else:
            groups.append({
                "positions": order["positions"], "balance": order["balance"],
                "balanced": order["balanced"], "sentence": order["balance_sentence"],
                "measures": [order["label"]],
            })  # fmt: skip
    return groups


def report_view(report: Report) -> dict[str, Any]:
    """Everything the analysis page shows."""
    orders = [order_view(c) for c in report.order_checks]
    return {
        "measures": [measure_view(r) for r in report.analyses],
        "orders": orders,
        "balance_groups": balance_groups(orders),
    }

"""The report on a terminal: rich tables and the sentences (used by ``dualguide analyze``)."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

from app.analysis.order_check import OrderCheck
from app.analysis.pformat import format_df, format_number, format_p
from app.analysis.repeated_measures import MeasureAnalysis
from app.analysis.report import Report
from app.analysis.sentences import bullet, describe


def descriptives_table(result: MeasureAnalysis) -> Table:
    """Mean, SD and SE per condition of one measure."""
    table = Table()
    for column in ("", "n", "mean", "SD", "SE"):
        table.add_column(column, justify="left" if not column else "right")
    for s in result.summaries:
        table.add_row(result.label(s.condition), str(s.n), format_number(s.mean),
                      format_number(s.sd), format_number(s.sem))  # fmt: skip
    return table


def tests_table(result: MeasureAnalysis) -> Table:
    """The omnibus test and the post-hoc pairs of one measure."""
    table = Table(show_header=True)
    for column in ("test", "statistic", "df", "p", "effect size", "sphericity"):
        table.add_column(column)
    anova = result.anova
    if anova is not None:
        sphericity = (
            f"W = {anova.mauchly_w:.3f}, p = {anova.mauchly_p:.3f}, \u03b5 = {anova.eps:.3f}"
            if anova.sphericity_tested
            else "not tested"
        )
        table.add_row(
            "RM-ANOVA" + (" (GG)" if anova.corrected else ""),
            f"F = {anova.f:.2f}",
            f"{format_df(anova.df1_reported, corrected=anova.corrected)}, "
            f"{format_df(anova.df2_reported, corrected=anova.corrected)}",
            format_p(anova.p, prefix=False),
            f"\u03b7\u00b2G = {anova.ng2:.3f}, \u03b7\u00b2p = {anova.np2:.3f}",
            sphericity,
        )
    for pair in result.pairwise:
        table.add_row(
            f"{result.label(pair.a)} vs {result.label(pair.b)}",
            f"t = {pair.t:.2f}",
            format_df(pair.dof),
            format_p(pair.p_corr, prefix=False) + f" ({result.correction})",
            f"g = {pair.hedges:.2f}",
            "",
        )
    return table


def print_report(report: Report, console: Console | None = None) -> None:
    """Print every measure's tables, exclusions and sentence, then the order checks."""
    console = console or Console()
    if report.title:
        console.rule(report.title)
    print_left_out(report, console)
    for result in report.analyses:
        _print_one(console, result, f"{result.measure.label} by {result.factor}")
    for check in report.order_checks:
        _print_order(console, check)
    console.rule("Sentences")
    for result in report.analyses:
        console.print(f"\u2022 {bullet(result)}", highlight=False, soft_wrap=True)


def print_left_out(report: Report, console: Console) -> None:
    """Who is left out of which measures and why (a study's report), and the evaluations
    still running."""
    if report.pending_evaluations:
        n = report.pending_evaluations
        console.print(
            f"{n} final evaluation{'s' * (n > 1)} still running: final_return / "
            "final_success come when they end (dualguide analyze --wait waits for them)",
            style="yellow",
            highlight=False,
            soft_wrap=True,
        )
    if not report.left_out:
        return
    console.print("Left out", style="bold")
    for o in report.left_out:
        console.print(
            f"  participant {o.subject}: {o.why} ({o.detail}); out of {', '.join(o.measures)}",
            style="yellow",
            highlight=False,
            soft_wrap=True,
        )
    console.print()


def _print_one(console: Console, result: MeasureAnalysis, title: str) -> None:
    console.print(title, style="bold", highlight=False, soft_wrap=True)
    console.print(descriptives_table(result))
    console.print(tests_table(result))
    for e in result.exclusions:
        console.print(
            f"  excluded {e.subject}: {e.reason}", style="yellow", highlight=False, soft_wrap=True
        )
    if result.note:
        console.print(f"  note: {result.note}", style="yellow", highlight=False, soft_wrap=True)
    console.print(describe(result), highlight=False, soft_wrap=True)
    console.print()


def _print_order(console: Console, check: OrderCheck) -> None:
    result = check.analysis
    _print_one(console, result, f"Order check: {result.measure.label} by trial position")
    console.print("Conditions per trial position", style="bold")
    balance = Table()
    balance.add_column(str(check.balance.index.name))
    for column in check.balance.columns:
        balance.add_column(str(column), justify="right")
    for condition, counts in check.balance.iterrows():
        balance.add_row(str(condition), *(str(int(c)) for c in counts))
    console.print(balance)
    console.print(check.sentence(), highlight=False, soft_wrap=True)
    console.print()

"""``dualguide analyze``: repeated-measures ANOVA per measure, printed as tables and appendix sentences."""

from __future__ import annotations

from pathlib import Path

import typer

from app.cli._app import cli


@cli.command()
def analyze(
    csv: Path | None = typer.Option(
        None, help="A long-format CSV: one row per participant and condition."
    ),
    dv: list[str] = typer.Option(
        [],
        help="A numeric column to analyse (repeat for several). T, NFC, E, I, C get the appendix's words.",
    ),
    within: str = typer.Option("condition", help="The column naming the condition."),
    subject: str = typer.Option("participant", help="The column naming the participant."),
    order: str | None = typer.Option(None, help="The trial-position column: adds the order check."),
    lower_is_better: list[str] = typer.Option(
        [], help="A --dv column where lower is better (repeatable)."
    ),
    correction: str = typer.Option("holm", help="Post-hoc p correction: holm, bonferroni or none."),
    alpha: float = typer.Option(0.05, help="Significance level."),
    average_duplicates: bool = typer.Option(
        False,
        help="Average several rows of one participant and condition (default: exclude that participant).",
    ),
    noun: str = typer.Option("conditions", help="What the conditions are called in the sentences."),
    data_dir: Path | None = typer.Option(None, help="The server's data folder (with --study)."),
    study: str | None = typer.Option(None, help="A study id or name in --data-dir."),
    out: Path | None = typer.Option(None, help="Write the statistics CSV here."),
    wait: bool = typer.Option(
        False,
        "--wait",
        help="With --study: first wait for the final evaluations of done trials still "
        "running (their final_return / final_success), at most --wait-timeout.",
    ),
    wait_timeout: float = typer.Option(600.0, min=0, help="Seconds --wait waits at most."),
) -> None:
    """Analyse a long-format CSV (--csv) or a study of the server (--data-dir, --study)."""
    import pandas as pd

    from app.analysis.complete_cases import AnalysisInputError
    from app.analysis.console import print_report
    from app.analysis.report import analyse
    from app.contracts.measures import measure_for
    from app.services.csv_safe import safe_frame

    if (csv is None) == (data_dir is None):
        raise typer.BadParameter("give either --csv or --data-dir with --study")
    try:
        if csv is not None:
            if not dv:
                raise typer.BadParameter("--csv needs at least one --dv column")
            data = pd.read_csv(csv)
            measures = [measure_for(c, lower_is_better=c in lower_is_better) for c in dv]
            report = analyse(
                data,
                measures,
                within,
                subject,
                position=order,
                correction=correction,
                alpha=alpha,
                noun=noun,
                title=str(csv),
                duplicates="mean" if average_duplicates else "exclude",
            )
        else:
            from app.analysis.study_data import analyse_study_dir

            if study is None:
                raise typer.BadParameter("--data-dir needs --study")
            report = analyse_study_dir(
                data_dir,
                study,
                extra=dv,
                correction=correction,
                alpha=alpha,
                wait_s=wait_timeout if wait else 0.0,
                say=lambda n: typer.echo(
                    f"waiting for {n} final evaluation{'s' * (n > 1)} still running...", err=True
                ),
            )
            left = report.pending_evaluations
            if wait and left:
                typer.echo(
                    f"warning: {left} final evaluation{'s' * (left > 1)} still running "
                    f"after {wait_timeout:g} s; analysed without them",
                    err=True,
                )
    except (AnalysisInputError, FileNotFoundError, pd.errors.ParserError) as error:
        typer.echo(f"error: {error}", err=True)
        raise typer.Exit(2) from error
    print_report(report)
    if out is not None:
        safe_frame(report.statistics_frame()).to_csv(out, index=False)
        typer.echo(f"statistics written to {out}")

"""``dualguide doctor``: what this machine has and lacks for running studies."""

from __future__ import annotations

from pathlib import Path

import typer

from app.cli._app import cli


@cli.command()
def doctor(
    data_dir: Path = typer.Option(
        None, help="The data folder the server will use (DUALGUIDE_DATA_DIR; default: data)."
    ),
    min_free_gb: float = typer.Option(
        1.0, min=0.0, help="Free disk space the data folder needs (GB), for clips and checkpoints."
    ),
) -> None:
    """Check EGL rendering, H.264 encoding, the database, free disk and Ray; say what to
    install for each missing piece. Exits 1 when something required is missing."""
    import sys

    from app.core.version import code_version
    from app.services.doctor import run_checks

    typer.echo(f"dualguide {code_version()} (Python {sys.version.split()[0]}, {sys.prefix})")
    failed = []
    for check in run_checks(data_dir, min_free_gb):
        typer.echo(f"{check.status:<5} {check.name:<15} {check.detail}")
        if check.fix:
            typer.echo(f"{'':<5} {'':<15} fix: {check.fix}")
        if check.failed:
            failed.append(check.name)
    if failed:
        typer.echo(f"{len(failed)} missing: {', '.join(failed)}", err=True)
        raise typer.Exit(1)
    typer.echo("everything a study needs is here")

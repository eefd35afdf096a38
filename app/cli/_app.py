"""The one typer application that every command module registers on."""

import typer

cli = typer.Typer(
    name="dualguide",
    help="Human-in-the-loop robot-learning studies with a dual representation.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)


def _print_version(value: bool) -> None:
    if value:
        from app.core.version import code_version

        typer.echo(f"dualguide {code_version()}")
        raise typer.Exit()


@cli.callback()
def _root(
    version: bool = typer.Option(
        False,
        "--version",
        callback=_print_version,
        is_eager=True,
        help="Print the version and the git commit it was built from (the exports' "
        "code_version), then exit.",
    ),
) -> None:
    """Human-in-the-loop robot-learning studies with a dual representation."""

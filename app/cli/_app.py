"""The one typer application that every command module registers on."""

import typer

cli = typer.Typer(
    name="dualguide",
    help="Human-in-the-loop robot-learning studies with a dual representation.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)


@cli.callback()
def _root() -> None:
    """Human-in-the-loop robot-learning studies with a dual representation."""

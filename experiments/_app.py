"""The experiments' typer application, which every experiments command module registers on."""

import typer

cli = typer.Typer(help="Simulation experiments with the learners.", no_args_is_help=True)

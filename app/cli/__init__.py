"""``dualguide`` command line. Each command group lives in its own module.

The server's commands are here; the experiments' (``simulate``, ``train-oracle``,
``evaluative-report``, ``preference`` ...) come from :mod:`experiments.cli`.

Modules import heavy libraries (torch, robosuite) inside the command functions so that
``dualguide --help`` stays fast.
"""

from app.cli import (  # noqa: F401  (importing registers the commands)
    analysis_commands,
    server_commands,
    sim_commands,
    study_commands,
)
from app.cli._app import cli
from experiments.cli import cli as experiments_cli

# the experiments' commands (sweeps, oracles, reports) sit beside the server's
cli.add_typer(experiments_cli)


def main() -> None:
    cli()

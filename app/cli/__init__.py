"""``dualguide`` command line. Each command group lives in its own module.

The server's commands are here; the experiments' (``simulate``, ``train-oracle``,
``evaluative-report``, ``preference`` ...) come from :mod:`experiments.cli`.

Modules import heavy libraries (torch, robosuite) inside the command functions so that
``dualguide --help`` stays fast.
"""

from app.cli import (  # noqa: F401  (importing registers the commands)
    analysis_commands,
    doctor_commands,
    real_commands,
    server_commands,
    sim_commands,
    study_commands,
)
from app.cli._app import cli
from experiments.cli import cli as experiments_cli

# the experiments' commands (sweeps, oracles, reports) sit beside the server's
cli.add_typer(experiments_cli)

OPTIONAL_VALUE = {"--ray": "local"}  # options whose value may be left out, and its default


def with_optional_values(argv: list[str]) -> list[str]:
    """``argv`` with the default filled in where an option in OPTIONAL_VALUE has no value.

    ``--ray`` alone means a local Ray, ``--ray HOST:PORT`` a cluster (click's options take
    a value or none, not both, so the missing value is written in before parsing).
    """
    out: list[str] = []
    for i, arg in enumerate(argv):
        out.append(arg)
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if arg in OPTIONAL_VALUE and (nxt is None or nxt.startswith("-")):
            out.append(OPTIONAL_VALUE[arg])
    return out


def main() -> None:
    import sys

    cli(args=with_optional_values(sys.argv[1:]))

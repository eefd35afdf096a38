"""``dualguide`` command line. Each command group lives in its own module.

Modules import heavy libraries (torch, robosuite) inside the command functions so that
``dualguide --help`` stays fast.
"""

from app.cli import (  # noqa: F401  (importing registers the commands)
    analysis_commands,
    evaluative_commands,
    preference_commands,
    real_commands,
    server_commands,
    sim_commands,
    study_commands,
)
from app.cli._app import cli


def main() -> None:
    cli()

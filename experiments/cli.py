"""The experiments' commands on their own typer application (``dualguide`` adds them).

``train-oracle``, ``eval-oracle``, ``simulate``, ``evaluative-report`` (evaluative) and
``preference``, ``preference-pool``, ``preference-sac`` (preference). Heavy imports (torch,
SB3, robosuite) happen inside the commands so ``--help`` stays fast.
"""

from experiments._app import cli
from experiments.evaluative import commands as _evaluative  # noqa: F401 (registers)
from experiments.preference import commands as _preference  # noqa: F401 (registers)

__all__ = ["cli"]

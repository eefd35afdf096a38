"""The authors' figures per task that the evaluative reports compare against.

The experiments' part of a task's profile (``learners.profiles``), keyed by its name: a
task the authors did not run has no row (its reports print our figures alone).

- ``cumulative_reward``: cumulative training reward (5 seeds) at Table 4's budgets,
  150k / 100k / 100k steps, from DESIGN.md (the authors' logged runs);
- ``dref_queried``: their DREF's mean fraction of steps queried over that budget (the
  paper's means); every other condition's paper figure is its set rate
  (``EvaluativeAlgorithm.rate``);
- ``matched``: their mean cumulative training reward at 2.5k / 5k / 10k / 20k steps
  (DESIGN.md "The same runs at smaller budgets", rebuilt from ``rollout/ep_rew_mean``), in
  the order of :data:`MATCHED_ORDER`;
- ``dref_early``: their DREF's query rate early in training, as logged;
- ``successes``: their cumulative successes, rebuilt from their logs (DESIGN.md "What the
  authors' learners were really given");
- ``dref_cumulative_rate``: Reaching DREF's cumulative ask rate ("" where not rebuilt).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from sim.catalog import LUNAR_LANDER, PLACING_SIM, REACHING_SIM

#: The conditions of ``PaperFigures.matched``, in DESIGN.md's order: DREF / EF-100 / EF-50
#: / EF-25 / EF at the paper's rate (each profile's ``paper_rate``) / SAC.
PAPER_RATE = "paper-rate"
MATCHED_ORDER = ("dref", "ef-100", "ef-50", "ef-25", PAPER_RATE, "sac")


@dataclass(frozen=True)
class PaperFigures:
    """The authors' figures of one task (the module docstring says where each is from)."""

    cumulative_reward: Mapping[str, float]
    dref_queried: float
    matched: Mapping[int, tuple[float, ...]]
    dref_early: str
    successes: Mapping[int, Mapping[str, int]] = field(default_factory=dict)
    dref_cumulative_rate: str = ""


PAPER: dict[str, PaperFigures] = {
    LUNAR_LANDER.name: PaperFigures(
        cumulative_reward={
            "dref": 19.1e3,
            "ef-100": 17.1e3,
            "ef-50": 14.2e3,
            "ef-25": 8.5e3,
            "sac": 6.5e3,
        },
        dref_queried=0.063,
        matched={
            5000: (-59, -184, -304, -593, -1055, -333),
            10000: (484, 338, 116, -801, -2096, -787),
            20000: (1817, 1559, 605, -1619, -4537, -1284),
        },
        dref_early="about 80 % by 5k steps",
    ),
    REACHING_SIM.name: PaperFigures(
        cumulative_reward={
            "dref": 11.4e3,
            "ef-100": 11.4e3,
            "ef-50": 10.4e3,
            "ef-25": 9.6e3,
            "sac": 6.2e3,
        },
        dref_queried=0.0156,
        matched={
            2500: (18, 42, 16, 2, 0, 0),
            5000: (145, 224, 121, 46, 15, 0),
            10000: (390, 673, 286, 152, 133, 6),
            20000: (1494, 1668, 1121, 536, 773, 32),
        },
        dref_early="24–58 % of the first 2.4k steps",
        successes={10000: {"ef-100": 273, "dref": 160}},
        dref_cumulative_rate=(
            "cumulative ask rate 1.0 at 0.7k steps, 0.44 at 1.6k, 0.37 at 5k, 0.25 at 10k"
        ),
    ),
    PLACING_SIM.name: PaperFigures(
        cumulative_reward={
            "dref": 43.3e3,
            "ef-100": 43.6e3,
            "ef-50": 23.4e3,
            "ef-25": 23.7e3,
            "sac": 16.4e3,
        },
        dref_queried=0.084,
        matched={
            2500: (30, 6, 10, 0, 0, 10),
            5000: (380, 118, 110, 60, 15, 20),
            10000: (1355, 904, 670, 515, 20, 30),
            20000: (2340, 2266, 1405, 660, 110, 475),
        },
        dref_early="43–94 % of the first 5k steps",
        successes={
            5000: {"dref": 17, "ef-100": 5, "sac": 1},
            10000: {"dref": 56, "ef-100": 33, "sac": 1},
        },
    ),
}


def paper(task: str) -> PaperFigures | None:
    """The authors' figures of a task, or None where they did not run it."""
    return PAPER.get(task)

"""The catalog of tasks: each task's sim-level profile (:class:`TaskEntry`), written once.

Importable without MuJoCo, robosuite, Box2D or torch, so the study server's web process,
the learners' configs and the sim registry all read the same list (``learners.catalog``
adds the algorithms and budgets on top). The order is the appendix's (section 1).

The real tasks (Reaching-Real, Placing-Real: ``sim.real``) are listed apart, in
``REAL_TASKS``: they share their simulated twin's scene graph and are offered only where
a robot is configured (``offered``); ``TASKS`` / ``TASK_NAMES`` stay the simulated ones
(what ``sim.make`` builds without an arm).

The scene-graph names are those of Tables 1-3 (Lunar-Lander: all 12 predicates of
Table 1, although its caption says 11); each task module builds its ``scene_graph``
columns in this order, and preference features name their scene-graph columns from here.

A task is one entry here (plus its env module); the learners' part of its profile is
one row of :mod:`learners.profiles`, keyed by the entry.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass


@dataclass(frozen=True)
class TaskEntry:
    """One task of the appendix.

    name: the id ``sim.make`` takes ("reaching-sim").
    title: how pages name it ("Reaching-Sim").
    scene_graph_names: the predicate of each abstract-state dimension, in column order.

    factory: ``module:Class`` of its env (``sim.registry`` and ``sim.real`` build it; a
        real task's class takes the arm's backend first).
    aliases: other spellings ``sim.make`` accepts ("reaching").

    real: whether it runs on a physical arm (``sim.real``; needs a configured robot).
    twin: the simulated task a real one mirrors (its layout, scene graph and defaults).
    rules: the task rules it has (``sim.base.TASK_RULES``), the first its default.
    gripper: whether its last action dimension opens the gripper (Placing: opening it
        releases the ball and ends the episode).
    crashes: whether an episode that terminates without success is a failure the task
        can name (Lunar-Lander's crash).
    solved_return: an episode return that counts as a success where the env reports no
        ``is_success`` (Lunar-Lander's usual "solved" bar); None: none does.
    robosuite: whether it is built on robosuite (``sim._robosuite``): a build costs
        0.2-1.9 s of CPU, so trial workers build its envs ahead (``sim.registry.prebuild``).
    """

    name: str
    title: str
    scene_graph_names: tuple[str, ...]
    factory: str
    aliases: tuple[str, ...] = ()
    real: bool = False
    twin: str = ""
    rules: tuple[str, ...] = ("appendix", "authors")
    gripper: bool = False
    crashes: bool = False
    solved_return: float | None = None
    robosuite: bool = False

    def rules_for(self, wanted: str) -> str:
        """``wanted`` if this task has those rules, else its default rules."""
        return wanted if wanted in self.rules else self.rules[0]


LUNAR_LANDER = TaskEntry(
    "lunar-lander",
    "Lunar-Lander",
    (
        "left(lander, flag1)",
        "left(lander, flag2)",
        "above(lander, flags)",
        "left(lander, pad)",
        "above(lander, pad)",
        "upright(lander)",
        "on(mainEngine)",
        "on(leftEngine)",
        "on(rightEngine)",
        "contact(leftLeg, ground)",
        "contact(rightLeg, ground)",
        "fast(lander)",
    ),
    factory="sim.lunar_lander:LunarLanderEnv",
    aliases=("lunarlander",),
    rules=("appendix",),
    crashes=True,
    solved_return=200.0,
)
REACHING_SIM = TaskEntry(
    "reaching-sim",
    "Reaching-Sim",
    (
        "left(gripper, redLine)",
        "left(gripper, greenLine)",
        "inFront(gripper, blueLine)",
        "inFront(gripper, blackLine)",
    ),
    factory="sim.reaching:ReachingSimEnv",
    aliases=("reaching",),
    robosuite=True,
)
PLACING_SIM = TaskEntry(
    "placing-sim",
    "Placing-Sim",
    (
        "left(gripper, beam1)",
        "left(gripper, beam2)",
        "inFront(gripper, beam3)",
        "inFront(gripper, beam4)",
        "above(gripper, hoop)",
        "inside(gripper, ball)",
    ),
    factory="sim.placing:PlacingSimEnv",
    aliases=("placing",),
    gripper=True,
    robosuite=True,
)

#: Every task, by name, in the appendix's order.
TASKS: dict[str, TaskEntry] = {t.name: t for t in (LUNAR_LANDER, REACHING_SIM, PLACING_SIM)}

TASK_NAMES: tuple[str, ...] = tuple(TASKS)
"""Names ``sim.make`` accepts without an arm, in the appendix's order."""

REACHING_REAL = TaskEntry(
    "reaching-real",
    "Reaching-Real",
    REACHING_SIM.scene_graph_names,
    factory="sim.real.tasks:ReachingRealEnv",
    real=True,
    twin=REACHING_SIM.name,
)
PLACING_REAL = TaskEntry(
    "placing-real",
    "Placing-Real",
    PLACING_SIM.scene_graph_names,
    factory="sim.real.tasks:PlacingRealEnv",
    real=True,
    twin=PLACING_SIM.name,
    gripper=True,
)
#: The tasks on a physical arm (``sim.real``): offered only where a robot is configured.
REAL_TASKS: dict[str, TaskEntry] = {t.name: t for t in (REACHING_REAL, PLACING_REAL)}
REAL_TASK_NAMES: tuple[str, ...] = tuple(REAL_TASKS)
ALL_TASKS: dict[str, TaskEntry] = {**TASKS, **REAL_TASKS}


def offered(robot_configured: bool) -> dict[str, TaskEntry]:
    """The tasks a study may choose: the simulated ones, and the real ones with a robot."""
    return dict(ALL_TASKS) if robot_configured else dict(TASKS)


def twin(name: str) -> str:
    """The simulated task whose defaults a task uses (itself for a simulated task)."""
    entry = task(name)
    return entry.twin or entry.name


class UnknownTask(ValueError):
    """A task name that is not in the catalog."""


def task(name: str) -> TaskEntry:
    """The catalog entry of a task, or :class:`UnknownTask` naming the known ones."""
    try:
        return ALL_TASKS[name]
    except KeyError:
        raise UnknownTask(f"unknown task {name!r}; choose one of {', '.join(ALL_TASKS)}") from None


def env_class(name: str) -> type:
    """The env class of a task (its entry's ``factory``), imported on first use."""
    module, _, cls = task(name).factory.partition(":")
    return getattr(importlib.import_module(module), cls)


def scene_graph_names(name: str, *indexes: int) -> tuple[str, ...]:
    """The task's scene-graph names (all, or those at ``indexes``, in that order)."""
    names = task(name).scene_graph_names
    return tuple(names[i] for i in indexes) if indexes else names

"""The catalog of tasks: names, display names and scene-graph dimension names, written once.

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
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TaskEntry:
    """One task of the appendix.

    name: the id ``sim.make`` takes ("reaching-sim").
    title: how pages name it ("Reaching-Sim").
    scene_graph_names: the predicate of each abstract-state dimension, in column order.

    real: whether it runs on a physical arm (``sim.real``; needs a configured robot).
    twin: the simulated task a real one mirrors (its layout, scene graph and defaults).
    """

    name: str
    title: str
    scene_graph_names: tuple[str, ...]
    real: bool = False
    twin: str = ""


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
)

#: Every task, by name, in the appendix's order.
TASKS: dict[str, TaskEntry] = {t.name: t for t in (LUNAR_LANDER, REACHING_SIM, PLACING_SIM)}

TASK_NAMES: tuple[str, ...] = tuple(TASKS)
"""Names ``sim.make`` accepts without an arm, in the appendix's order."""

REACHING_REAL = TaskEntry(
    "reaching-real",
    "Reaching-Real",
    REACHING_SIM.scene_graph_names,
    real=True,
    twin=REACHING_SIM.name,
)
PLACING_REAL = TaskEntry(
    "placing-real",
    "Placing-Real",
    PLACING_SIM.scene_graph_names,
    real=True,
    twin=PLACING_SIM.name,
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


def scene_graph_names(name: str, *indexes: int) -> tuple[str, ...]:
    """The task's scene-graph names (all, or those at ``indexes``, in that order)."""
    names = task(name).scene_graph_names
    return tuple(names[i] for i in indexes) if indexes else names

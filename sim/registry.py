"""The task registry: ``make(name, **kwargs)`` builds one of the appendix's simulated tasks.

The list of tasks is :mod:`sim.catalog` (importable without the simulators).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from sim.base import TaskEnv, TaskError
from sim.catalog import LUNAR_LANDER, PLACING_SIM, REACHING_SIM, REAL_TASK_NAMES, TASK_NAMES


def _lunar_lander(**kwargs: Any) -> TaskEnv:
    from sim.lunar_lander import LunarLanderEnv

    return LunarLanderEnv(**kwargs)


def _reaching(**kwargs: Any) -> TaskEnv:
    from sim.reaching import ReachingSimEnv

    return ReachingSimEnv(**kwargs)


def _placing(**kwargs: Any) -> TaskEnv:
    from sim.placing import PlacingSimEnv

    return PlacingSimEnv(**kwargs)


# one builder per catalog entry (sim.catalog is the list of tasks)
_BUILDERS: dict[str, Callable[..., TaskEnv]] = {
    LUNAR_LANDER.name: _lunar_lander,
    REACHING_SIM.name: _reaching,
    PLACING_SIM.name: _placing,
}
assert tuple(_BUILDERS) == TASK_NAMES, "sim.catalog and the registry's builders differ"


def make(name: str, **kwargs: Any) -> TaskEnv:
    """Build the task ``name`` (one of ``TASK_NAMES``); kwargs go to its env class.

    Returns the task env itself (no gymnasium wrappers), so ``scene_graph``,
    ``snapshot``/``restore``, ``place`` and ``render`` are reachable on it. Common kwargs:
    ``render_size=(width, height)`` and ``max_episode_steps``.

    A real task ("reaching-real", "placing-real") is built on the configured robot
    (``sim.real.make_real_task``; the setting ``DUALGUIDE_ROBOT`` names its calibration
    file); without one it raises ``sim.real.CalibrationError`` (a ``TaskError``).
    """
    key = name.strip().lower().replace("_", "-")
    if key in REAL_TASK_NAMES:
        from sim.real import make_real_task

        return make_real_task(key, **kwargs)
    aliases = {"lunarlander": "lunar-lander", "reaching": "reaching-sim", "placing": "placing-sim"}
    key = aliases.get(key.replace("-", ""), key) if key not in _BUILDERS else key
    if key not in _BUILDERS:
        raise TaskError(f"unknown task {name!r}; choose one of {', '.join(TASK_NAMES)}")
    return _BUILDERS[key](**kwargs)

"""The task registry: ``make(name, **kwargs)`` builds one of the appendix's simulated tasks."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from sim.base import TaskEnv, TaskError

TASK_NAMES: tuple[str, ...] = ("lunar-lander", "reaching-sim", "placing-sim")
"""Names ``make`` accepts, in the appendix's order."""


def _lunar_lander(**kwargs: Any) -> TaskEnv:
    from sim.lunar_lander import LunarLanderEnv

    return LunarLanderEnv(**kwargs)


def _reaching(**kwargs: Any) -> TaskEnv:
    from sim.reaching import ReachingSimEnv

    return ReachingSimEnv(**kwargs)


def _placing(**kwargs: Any) -> TaskEnv:
    from sim.placing import PlacingSimEnv

    return PlacingSimEnv(**kwargs)


_BUILDERS: dict[str, Callable[..., TaskEnv]] = {
    "lunar-lander": _lunar_lander,
    "reaching-sim": _reaching,
    "placing-sim": _placing,
}


def make(name: str, **kwargs: Any) -> TaskEnv:
    """Build the task ``name`` (one of ``TASK_NAMES``); kwargs go to its env class.

    Returns the task env itself (no gymnasium wrappers), so ``scene_graph``,
    ``snapshot``/``restore``, ``place`` and ``render`` are reachable on it. Common kwargs:
    ``render_size=(width, height)`` and ``max_episode_steps``.
    """
    key = name.strip().lower().replace("_", "-")
    aliases = {"lunarlander": "lunar-lander", "reaching": "reaching-sim", "placing": "placing-sim"}
    key = aliases.get(key.replace("-", ""), key) if key not in _BUILDERS else key
    if key not in _BUILDERS:
        raise TaskError(f"unknown task {name!r}; choose one of {', '.join(TASK_NAMES)}")
    return _BUILDERS[key](**kwargs)

"""The task environments the evaluative learners train on: ``sim.make`` and its contract.

``sim.make`` returns the task env itself (no wrappers) with
``scene_graph(state, action)``, ``snapshot()``/``restore()``, the horizon reported as
``truncated`` and ``info["is_success"]`` on every step.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from learners.evaluative.config import ConfigError, check_task
from sim import catalog

SceneGraphFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


def make_env(
    task: str, seed: int | None = None, rules: str = "appendix", scene_graph: str = "appendix"
) -> gym.Env:
    """A fresh environment of the task, from ``sim.make``, on the given task rules and
    scene graph (``sim.base.TASK_RULES``; Lunar-Lander has only the appendix's)."""
    check_task(task)
    os.environ.setdefault("MUJOCO_GL", "egl")
    import sim

    kwargs: dict[str, str] = {}
    if rules != "appendix" or scene_graph != "appendix":
        entry = catalog.task(task)
        if len(entry.rules) == 1:  # no choice of rules or scene graph (sim checks the names)
            raise ConfigError(f"{task} runs on its {entry.rules[0]} rules only")
        kwargs = {"rules": rules, "scene_graph": scene_graph}
    env = sim.make(task, **kwargs)
    if seed is not None:
        env.action_space.seed(seed)
    return env


def scene_graph_fn(env: gym.Env) -> SceneGraphFn:
    """g = scene_graph(s, a) of the env, as a boolean vector."""
    fn = env.unwrapped.scene_graph
    return lambda state, action: np.asarray(fn(state, action), dtype=bool)


def supports_snapshots(env: gym.Env) -> bool:
    """Whether the env offers ``snapshot()`` / ``restore()`` (the sim contract)."""
    base = env.unwrapped
    return callable(getattr(base, "snapshot", None)) and callable(getattr(base, "restore", None))


def is_success(task: str, info: dict[str, Any], episode_return: float) -> bool:
    """Whether a finished episode counts as a success: the env's ``info["is_success"]``.

    (sim's Lunar-Lander reports a landing at rest as success.) An env without the flag
    falls back to the task's ``solved_return`` (Lunar-Lander's usual "solved" bar, an
    episode return >= 200); a task without one has no success then.
    """
    if "is_success" in info:
        return bool(info["is_success"])
    solved = catalog.task(task).solved_return
    return solved is not None and episode_return >= solved


def is_miss(task: str, info: dict[str, Any], terminated: bool) -> bool:
    """Whether this step was a failure the task can name: Placing's ball dropped elsewhere.

    A task with a gripper (Placing): a release that did not go through the hoop
    (``info["released"]`` without success; the appendix's -1). A task that ``crashes``
    (Lunar-Lander): terminated without landing at rest. Reaching has no failing end (an
    episode either arrives or runs out of time).
    """
    entry = catalog.task(task)
    if entry.gripper:
        return bool(info.get("released")) and not bool(info.get("is_success"))
    if entry.crashes:
        return terminated and not bool(info.get("is_success"))
    return False

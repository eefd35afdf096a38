"""The task environments the evaluative learners train on, through ``sim.make``.

Until the sim package provides ``sim.make`` (issue 2), Lunar-Lander falls back to
gymnasium's ``LunarLanderContinuous-v3`` with a local Table 1 scene graph, so the learners
can be developed and tested; the fallback goes once sim lands. Reaching/Placing need sim.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from learners.evaluative.config import check_task

SceneGraphFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


class TaskUnavailableError(RuntimeError):
    """A task whose environment cannot be built here (sim package missing a task)."""


def _sim_make() -> Callable[..., gym.Env] | None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import sim
    except ImportError:
        return None
    return getattr(sim, "make", None)


def make_env(task: str, seed: int | None = None) -> gym.Env:
    """A fresh environment of the task (``sim.make`` when available)."""
    check_task(task)
    make = _sim_make()
    if make is not None:
        env = make(task)
    elif task == "lunar-lander":
        env = gym.make("LunarLanderContinuous-v3")
    else:
        raise TaskUnavailableError(
            f"task {task!r} needs sim.make (issue 2), which this checkout does not have yet"
        )
    if seed is not None:
        env.action_space.seed(seed)
    return env


def scene_graph_fn(env: gym.Env) -> SceneGraphFn:
    """The env's ``scene_graph(state, action)`` (or the Lunar-Lander fallback)."""
    fn = getattr(env.unwrapped, "scene_graph", None)
    if fn is not None:
        return lambda state, action: np.asarray(fn(state, action), dtype=bool)
    return _lunar_lander_scene_graph


def supports_snapshots(env: gym.Env) -> bool:
    """Whether the env offers ``snapshot()`` / ``restore()`` (the sim interface)."""
    base = env.unwrapped
    return callable(getattr(base, "snapshot", None)) and callable(getattr(base, "restore", None))


def is_success(task: str, info: dict[str, Any], episode_return: float) -> bool:
    """Whether a finished episode counts as a success.

    ``info["is_success"]`` where the env reports it; Lunar-Lander in the gymnasium fallback
    reports none, so there an episode return >= 200 (the usual "solved") counts.
    """
    if "is_success" in info:
        return bool(info["is_success"])
    return task == "lunar-lander" and episode_return >= 200.0


# Fallback Table 1 scene graph (LunarLanderContinuous observation units: x, y are scaled so
# that the pad centre is x = 0 and the legs touch the pad at y = 0; flags stand at x = +-0.2,
# 50 px = 0.16 above the pad).
_FLAG_X = 0.2
_FLAG_TOP_Y = 0.16


def _lunar_lander_scene_graph(state: np.ndarray, action: np.ndarray) -> np.ndarray:
    x, y, vx, vy, angle = (float(v) for v in state[:5])
    main, lateral = float(action[0]), float(action[1])
    return np.array(
        [
            x < -_FLAG_X,  # left(lander, flag1)
            x < _FLAG_X,  # left(lander, flag2)
            y > _FLAG_TOP_Y,  # above(lander, flags)
            x < 0.0,  # left(lander, pad)
            abs(x) <= _FLAG_X and y > 0.0,  # above(lander, pad)
            abs(angle) <= 0.5,  # upright(lander)
            main > 0.0,  # on(mainEngine)
            lateral < -0.5,  # on(leftEngine)
            lateral > 0.5,  # on(rightEngine)
            state[6] > 0.5,  # contact(leftLeg, ground)
            state[7] > 0.5,  # contact(rightLeg, ground)
            float(np.hypot(vx, vy)) > 1.0,  # fast(lander)
        ],
        dtype=bool,
    )

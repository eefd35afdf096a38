"""Simulation tasks of the appendix (section 1), their scene graphs, rendering and clips.

Depends on nothing else of ours (the import direction is ``sim`` <- ``learners`` <- ``app``).

``sim.make(name, render_size=(320, 240), max_episode_steps=...)`` builds one of
``sim.TASK_NAMES`` (the simulated tasks of ``sim.catalog``) and returns the task env
itself (no wrappers). Every task keeps the contract of ``sim.base.TaskEnv``:
``reset``/``step`` (horizon -> ``truncated``, ``info["is_success"]``), the pure
``scene_graph(state, action)`` with ``scene_graph_names``, ``render()``, ``snapshot()`` /
``restore()``, ``place(position)``, ``decision_hz`` and ``max_episode_steps``.

Modules: ``lunar_lander`` (Table 1), ``reaching`` (Table 2), ``placing`` (Table 3), each
documenting its MDP choices; ``_robosuite`` (the Panda tasks' shared machinery and speed
settings); ``clips`` (H.264 MP4 with PyAV, frames of stored snapshots); ``real``
(Reaching-Real / Placing-Real on a Franka arm through franky-control, with their safety
rules, camera clips and a simulated arm for tests: ``sim.real.make_real_task``).
"""

import os

# Off-screen MuJoCo rendering on a machine without a display: Mesa's EGL.
os.environ.setdefault("MUJOCO_GL", "egl")

from sim.base import DEFAULT_RENDER_SIZE, TaskEnv, TaskError  # noqa: E402
from sim.registry import TASK_NAMES, make  # noqa: E402

__all__ = ["DEFAULT_RENDER_SIZE", "TASK_NAMES", "TaskEnv", "TaskError", "make"]

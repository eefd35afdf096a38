"""Simulation tasks of the appendix (section 1), their scene graphs, rendering and clips.

Depends on nothing else of ours (the import direction is ``sim`` <- ``learners`` <- ``app``).

``sim.make(name)`` builds one of ``sim.TASK_NAMES`` ("lunar-lander", "reaching-sim",
"placing-sim"); every task follows the contract of ``sim.base.TaskEnv``. Clips:
``sim.clips``. The real-robot backends (not implemented here): ``sim.real``.
"""

import os

# Off-screen MuJoCo rendering on a machine without a display: Mesa's EGL.
os.environ.setdefault("MUJOCO_GL", "egl")

from sim.base import DEFAULT_RENDER_SIZE, TaskEnv, TaskError  # noqa: E402
from sim.registry import TASK_NAMES, make  # noqa: E402

__all__ = ["DEFAULT_RENDER_SIZE", "TASK_NAMES", "TaskEnv", "TaskError", "make"]

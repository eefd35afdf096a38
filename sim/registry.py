"""The task registry: ``make(name, **kwargs)`` builds one of the appendix's simulated tasks.

The list of tasks is :mod:`sim.catalog` (importable without the simulators).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from sim.base import TaskEnv, TaskError
from sim.catalog import REAL_TASK_NAMES, TASK_NAMES, TASKS, env_class


def _builder(name: str) -> Callable[..., TaskEnv]:
    def build(**kwargs: Any) -> TaskEnv:
        return env_class(name)(**kwargs)

    build.__name__ = f"build_{name}"
    return build


#: One builder per simulated catalog entry (its ``factory``; sim.catalog is the list of tasks).
_BUILDERS: dict[str, Callable[..., TaskEnv]] = {name: _builder(name) for name in TASK_NAMES}
#: The other spellings ``make`` accepts (catalog ``aliases``), without dashes.
_ALIASES: dict[str, str] = {
    alias.replace("-", ""): entry.name for entry in TASKS.values() for alias in entry.aliases
}


#: Envs built ahead (``prebuild``), per task: handed out by ``make(task)`` without kwargs.
_PREBUILT: dict[str, list[TaskEnv]] = {}


def prebuild(name: str, count: int) -> int:
    """Build ``count`` envs of task ``name`` now, for later ``make(name)`` calls (no kwargs).

    Meant for a process that forks workers (the trial workers' fork server,
    ``app.workers.preload``): every forked child inherits its own copy of the envs built
    here, so its first ``count`` ``make(name)`` calls cost nothing. Measured in the browser
    bench's workers (``perf``, ``cProfile`` with CPU time): building a Panda env there took
    0.2-1.9 s of CPU, a third of it the kernel zeroing pages of the compiled model's 67 MB
    buffer (``mj_makeModel``), three builds per evaluative trial (learner, clip renderer,
    final evaluation). An env built ahead is as ``make`` builds it (building draws on no
    global random state; a task is seeded at ``reset``), its offscreen renderer is made on
    its first frame, in the child (no GL context crosses the fork), but the part of that
    first frame that needs no GL (``prepare_frames``: coarsening the visual meshes, ~0.05 s)
    is done here; each env is handed out once per process. Returns how many are ready for
    ``name``.
    """
    key = _key(name)
    if key not in _BUILDERS:
        raise TaskError(f"{name!r} is built on its robot, not ahead")
    stash = _PREBUILT.setdefault(key, [])
    while len(stash) < count:
        env = _BUILDERS[key]()
        prepare = getattr(env.unwrapped, "prepare_frames", None)
        if prepare is not None:  # its first frame's GL-free work, paid once here
            prepare()
        stash.append(env)
    return len(stash)


def _key(name: str) -> str:
    key = name.strip().lower().replace("_", "-")
    if key in REAL_TASK_NAMES or key in _BUILDERS:
        return key
    key = _ALIASES.get(key.replace("-", ""), key)
    if key not in _BUILDERS:
        raise TaskError(f"unknown task {name!r}; choose one of {', '.join(TASK_NAMES)}")
    return key


def make(name: str, **kwargs: Any) -> TaskEnv:
    """Build the task ``name`` (one of ``TASK_NAMES``); kwargs go to its env class.

    Returns the task env itself (no gymnasium wrappers), so ``scene_graph``,
    ``snapshot``/``restore``, ``place`` and ``render`` are reachable on it. Common kwargs:
    ``render_size=(width, height)`` and ``max_episode_steps``.

    A real task (``sim.catalog.REAL_TASK_NAMES``) is built on the configured robot
    (``sim.real.make_real_task``; the setting ``DUALGUIDE_ROBOT`` names its calibration
    file); without one it raises ``sim.real.CalibrationError`` (a ``TaskError``).
    Without kwargs, an env built ahead by ``prebuild`` is handed out first.
    """
    key = _key(name)
    if key in REAL_TASK_NAMES:
        from sim.real import make_real_task

        return make_real_task(key, **kwargs)
    if not kwargs and _PREBUILT.get(key):
        return _PREBUILT[key].pop()
    return _BUILDERS[key](**kwargs)

"""Imported once by the worker fork server, so each trial's worker starts in milliseconds.

Importing torch, stable-baselines3, robosuite and the learners takes tens of seconds on a
busy 2-core machine; the fork server pays it once and every worker is a fork of it. No
renderer or GL context is created here (those must not cross a fork).

Two one-time costs that imports alone do not pay are paid here too (measured with
``bench/worker_start.py`` and cProfile: a forked worker's evaluative learner build went
from 3.7 s to 0.6 s on the 2-core machine):

- torch imports ``torch._dynamo`` on the first optimizer it builds (1.5-2.6 s: SB3 builds
  five Adams per learner);
- MuJoCo keeps compiled mesh assets in a process-wide cache: the first robosuite env of a
  process compiles the Panda's meshes (1.2-1.4 s), later ones take 0.26 s; and even those
  cost a forked worker 0.2-1.9 s of CPU each under load (most of it zeroing the pages of
  the compiled model's buffer), three per evaluative trial. ``PREBUILT`` envs per simulated
  arm task are built here (``sim.registry.prebuild``; no renderer: robosuite's are off, and
  the task's offscreen renderer is made on its first frame, in the worker): every forked
  worker gets its own copy of them, and its ``sim.make(task)`` calls take those first;
- robosuite's controllers use numba-compiled transforms, loaded from numba's on-disk cache
  on their first call (1.3 s of a worker's CPU, measured with cProfile): one step of a
  throw-away env per task here loads them for every worker.
"""

import ctypes
import os
import signal

# The fork server dies with the server (PR_SET_PDEATHSIG): a server killed with SIGKILL
# must not leave an orphaned fork server importing the learner stack for tens of seconds
# (its forked workers then die too, as they die with their parent).
try:
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)
except OSError:
    pass

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import importlib  # noqa: E402

for _name in (
    "numpy",
    "av",
    "sqlalchemy",
    "app.models",
    "app.workers.run_trial",
    "app.workers.learners",
    "torch",
    "stable_baselines3",
    "robosuite",
    "sim",
    "learners.evaluative",
    "learners.preference",
    # what a worker imports on its way to its first query (its trial's spec, the web
    # teacher, the look-aheads): 0.2 s here on an idle machine, paid by every worker else
    "app.db",
    "app.services.studies",
    "app.services.flow",
    "app.services.next_query",
    "app.workers.web_teacher",
    "app.workers.look_ahead",
    "app.workers.branch_ahead",
    "app.workers.factory",
    "learners.evaluative.branching",
    "sim.clips",
    "sqlalchemy.dialects.sqlite",
    "torch.utils.serialization",
):
    try:
        importlib.import_module(_name)
    except Exception:  # noqa: BLE001 (a missing optional part is imported, and fails, later)
        pass


#: Envs built ahead per simulated arm task. An evaluative trial's worker makes its learner's
#: and its clip renderer's before its first query, then the look-ahead's spare learners'
#: (up to three, one per answer: ``app.workers.branch_ahead``), and its final evaluation's
#: after the last answer. A spare learner's build cannot be interrupted, so an answer that
#: comes meanwhile waits for it: with an env built here it takes 0.3 s, without one up to
#: 1.5 s. Each env costs the fork server about 115 MB (shared with its workers until they
#: write to it) and 0.2-0.3 s of its start. Measured back to back on 2 cores
#: (``bench.browser_wait --only evaluative-1 --repeat 3 --no-cold``, two runs each): key ->
#: next clip p95 0.28 / 0.24 s with five, 0.26 / 0.32 s with three; the slowest answer
#: 0.44 / 0.35 s against 0.74 / 0.39 s.
PREBUILT = 5


def _warm_up() -> None:
    """Pay torch's and MuJoCo's first-use costs once, for every worker forked from here."""
    try:
        importlib.import_module("torch._dynamo")
    except Exception:  # noqa: BLE001 (torch missing: the learner's import fails later, clearly)
        pass
    try:
        import numpy as np

        from sim.catalog import TASKS
        from sim.registry import _BUILDERS, prebuild
    except Exception:  # noqa: BLE001
        return
    for task in (name for name, entry in TASKS.items() if entry.robosuite):
        try:
            # one step compiles robosuite's numba functions (its controllers' transforms),
            # which each worker would otherwise load from numba's cache on its first step
            env = _BUILDERS[task]()
            env.reset(seed=0)
            env.step(np.zeros(env.action_space.shape))
            env.close()
            prebuild(task, PREBUILT)
        except Exception:  # noqa: BLE001 (a task that cannot be built fails in its worker)
            pass


_warm_up()

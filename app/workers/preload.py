"""Imported once by the worker fork server, so each trial's worker starts in milliseconds.

Importing torch, stable-baselines3, robosuite and the learners takes tens of seconds on a
busy 2-core machine; the fork server pays it once and every worker is a fork of it. No
renderer or GL context is created here (those must not cross a fork).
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
):
    try:
        importlib.import_module(_name)
    except Exception:  # noqa: BLE001 (a missing optional part is imported, and fails, later)
        pass

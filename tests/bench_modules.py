"""The benchmarks' helper modules for tests, loaded from their files (bench/ is no package).

from tests.bench_modules import bench_learners, bench_loopback, bench_module
lb = bench_loopback()   # bench/loopback.py, loaded once as ``bench_loopback``
teacher = bench_learners().ScriptedTeacher()   # bench/learners.py, as ``bench_learners``
fuzz = bench_module("fuzz")   # any other bench/<stem>.py, as ``bench_<stem>``
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def bench_module(stem: str):  # noqa: ANN201 (a module)
    """bench/<stem>.py as the module ``bench_<stem>`` (loaded on the first call)."""
    name = f"bench_{stem}"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / "bench" / f"{stem}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


def bench_loopback():  # noqa: ANN201 (a module)
    """bench/loopback.py as the module ``bench_loopback`` (loaded on the first call)."""
    return bench_module("loopback")


def bench_learners():  # noqa: ANN201 (a module)
    """bench/learners.py (named like the ``learners`` package) as ``bench_learners``."""
    return bench_module("learners")

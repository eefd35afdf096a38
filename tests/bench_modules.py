"""The benchmarks' helper modules for tests, loaded from their files (bench/ is no package).

from tests.bench_modules import bench_loopback
lb = bench_loopback()   # bench/loopback.py, loaded once as ``bench_loopback``
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def bench_loopback():  # noqa: ANN201 (a module)
    """bench/loopback.py as the module ``bench_loopback`` (loaded on the first call)."""
    name = "bench_loopback"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / "bench" / "loopback.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]

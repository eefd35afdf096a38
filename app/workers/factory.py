"""Finding a learner factory by name: the real one (:mod:`app.workers.learners`) or a test's.

Kept apart from the contracts (:mod:`app.contracts.spec`), which the factories import:
naming the real factory there made the contracts and the factory import each other.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path
from types import ModuleType


def load_factory(name: str) -> ModuleType:
    """The factory module ``name``: a module path or a ``.py`` file path ('' = the real one)."""
    if not name:
        return importlib.import_module("app.workers.learners")
    if name.endswith(".py"):
        path = Path(name).resolve()
        module_spec = importlib.util.spec_from_file_location(f"_factory_{path.stem}", path)
        if module_spec is None or module_spec.loader is None:
            raise ImportError(f"cannot load learner factory {name}")
        module = importlib.util.module_from_spec(module_spec)
        sys.modules[module_spec.name] = module
        module_spec.loader.exec_module(module)
        return module
    return importlib.import_module(name)

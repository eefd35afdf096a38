"""Build hook of the wheel: it records the git commit it was built from.

Everything else about the package is declared in ``pyproject.toml``. ``build_py`` writes
``app/_build_info.py`` (``COMMIT = "<12 hex digits>[+dirty]"``) into the build, never into
the source tree, so an editable install keeps reading git (``app.core.version``). The
commit is the checkout's, or ``DUALGUIDE_BUILD_COMMIT`` when the build runs on a copy
without ``.git``.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent


def _read_git_commit(root: Path) -> str:
    # app.core.version by file: importing the app package would need its dependencies
    spec = importlib.util.spec_from_file_location(
        "_dualguide_version", HERE / "app/core/version.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.read_git_commit(root)


class BuildPyWithCommit(build_py):
    """``build_py`` that also writes ``app/_build_info.py`` (not in editable mode)."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        commit = os.environ.get("DUALGUIDE_BUILD_COMMIT") or _read_git_commit(HERE)
        target = Path(self.build_lib, "app", "_build_info.py")
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(
            f'"""Written by setup.py when the package was built."""\n\nCOMMIT = {commit!r}\n'
        )


setup(cmdclass={"build_py": BuildPyWithCommit})

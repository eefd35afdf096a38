"""MkDocs hooks (``hooks:`` in mkdocs.yml): the reference page, generated from the code.

At every build the site gets ``reference.md`` from ``scripts/gen_reference.py`` (the
commands of ``dualguide`` and the ``DUALGUIDE_*`` settings), as a page of the site that is
never written into ``docs/``, so it shows the code the site was built from.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

HERE = Path(__file__).resolve().parent


def _generator() -> Any:
    spec = importlib.util.spec_from_file_location("gen_reference", HERE / "gen_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def on_files(files: Files, config: Any) -> Files:
    """Add the generated reference page to the site's files."""
    files.append(File.generated(config, "reference.md", content=_generator().render()))
    return files

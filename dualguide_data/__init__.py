"""The study server's data files: page templates, static files, the Alembic migrations and
Alembic's configuration (``alembic.ini``).

In the repository they stay at the top (``templates/``, ``static/``, ``migrations/``,
``alembic.ini``); this package links to them, so an editable install reads them in place
and the wheel carries copies. The code finds them through :func:`resource`, never
relative to the source tree.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

NAMES = ("templates", "static", "migrations", "alembic.ini")


def resource(name: str) -> Path:
    """The file-system path of one of :data:`NAMES` (Jinja, Starlette and Alembic need one)."""
    if name not in NAMES:
        raise ValueError(f"no data file {name!r} (one of {', '.join(NAMES)})")
    found = files(__name__) / name
    if not isinstance(found, Path):  # a zipped install: pip never makes one
        raise RuntimeError(f"dualguide's data files must be on disk, not in {found}")
    return found.resolve()

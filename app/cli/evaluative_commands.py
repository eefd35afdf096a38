"""Commands of the evaluative part (filled in by its issue)."""

from app.cli._app import cli  # noqa: F401

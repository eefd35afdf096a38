"""Commands of the analysis part (filled in by its issue)."""

from app.cli._app import cli  # noqa: F401

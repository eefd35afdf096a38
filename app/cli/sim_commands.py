"""Commands of the sim part (filled in by its issue)."""

from app.cli._app import cli  # noqa: F401

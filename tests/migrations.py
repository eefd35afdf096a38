"""A database at an older revision of the schema, for the tests of one migration.

with old_database(tmp_path, database, "budget", "0006_study_names") as (url, engine):
    with engine.begin() as con:
        participant = insert_participant(con, study_id)
    migrate(url, "upgrade", "0007_budget_once")
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from alembic import command
from sqlalchemy import Connection, Engine, create_engine, text

from app.db import alembic_config
from tests import pg


def migrate(url: str, action: str, revision: str) -> None:
    """``alembic upgrade|downgrade revision`` on the database at ``url``."""
    getattr(command, action)(alembic_config(url), revision)


@contextmanager
def old_database(
    tmp_path: Path, database: str, name: str, revision: str
) -> Iterator[tuple[str, Engine]]:
    """A new database brought to ``revision``: a SQLite file in ``tmp_path``
    (``database="sqlite"``) or the database ``name`` on the session's PostgreSQL cluster
    (``"postgresql"``). Yields (its URL, an engine on it); the engine is disposed after."""
    if database == "sqlite":
        url = f"sqlite:///{tmp_path / 'old.db'}"
    elif database == "postgresql":
        url = pg.session_cluster().create_database(name)
    else:
        raise ValueError(f"database must be 'sqlite' or 'postgresql', not {database!r}")
    migrate(url, "upgrade", revision)
    engine = create_engine(url)
    try:
        yield url, engine
    finally:
        engine.dispose()


def insert_participant(con: Connection, study_id: int) -> int:
    """A participant of the study (number 0, token ``tok``, at the instructions) in the
    columns every revision has; its id."""
    con.execute(
        text(
            'insert into participant (study_id, number, token, "order", phase, '
            "current_position, created_at) values "
            "(:s, 0, 'tok', '[0]', 'instructions', 0, CURRENT_TIMESTAMP)"
        ),
        {"s": study_id},
    )
    return con.execute(text("select id from participant")).scalar_one()

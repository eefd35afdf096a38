"""Database engine, sessions and schema migration (Alembic, brought to head on start)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

from sqlalchemy import create_engine, event
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session, sessionmaker
from sqlalchemy.pool import StaticPool

if TYPE_CHECKING:
    from alembic.config import Config


def make_engine(url: str, **kwargs: Any) -> Engine:
    """An engine for ``url``; SQLite gets WAL, a busy timeout and foreign keys."""
    if url.startswith("sqlite"):
        engine = create_engine(
            url, connect_args={"timeout": 30, "check_same_thread": False}, **kwargs
        )

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_conn, _record) -> None:  # noqa: ANN001
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA busy_timeout=30000")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.close()

        return engine
    return create_engine(url, pool_pre_ping=True, **kwargs)


class DataVersion:
    """Whether another connection has committed since the last look: SQLite's
    ``PRAGMA data_version``, read on ``engine`` (keep it one connection, e.g. a
    :func:`poll_engine`: the value is per connection). The first look counts as a change."""

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self._version: Any = None

    def changed(self) -> bool:
        with self.engine.connect() as conn:
            version = conn.exec_driver_sql("PRAGMA data_version").scalar()
        changed = version != self._version
        self._version = version
        return changed


def poll_engine(engine: Engine) -> Engine:
    """One connection, for the reads the event loop itself makes (the participant's poll).

    A route answered on the event loop must never wait for the shared pool: its connections
    are held by thread-pool routes whose clean-up needs the event loop, so a checkout there
    could stall every request until the pool's timeout. The loop runs one poll at a time, so
    one connection (``StaticPool``) is enough. It is closed when ``engine`` is disposed.
    """
    url = engine.url.render_as_string(hide_password=False)
    if engine.dialect.name == "postgresql":
        # each statement is its own transaction (no BEGIN/ROLLBACK round trips), and no
        # ping before use: the poll's two reads are then two round trips, not five
        single = create_engine(url, poolclass=StaticPool, isolation_level="AUTOCOMMIT")
    else:
        single = make_engine(url, poolclass=StaticPool)

    @event.listens_for(engine, "engine_disposed")
    def _dispose(_engine: Engine) -> None:
        single.dispose()

    return single


def make_sessionmaker(engine: Engine) -> sessionmaker[Session]:
    """Sessions that keep loaded objects usable after commit."""
    return sessionmaker(engine, expire_on_commit=False)


def alembic_config(url: str) -> Config:
    """Alembic's configuration for ``url``, made in code: the migrations are the installed
    package's (``dualguide_data``), so no ``alembic.ini`` is read at run time (the file is
    there for running ``alembic`` by hand)."""
    from alembic.config import Config

    import dualguide_data

    cfg = Config()
    cfg.set_main_option("script_location", str(dualguide_data.resource("migrations")))
    cfg.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    cfg.attributes["configure_logger"] = False
    return cfg


def migration_head() -> str:
    """The newest migration's revision (the schema this code expects)."""
    from alembic.script import ScriptDirectory

    head = ScriptDirectory.from_config(alembic_config("sqlite://")).get_current_head()
    assert head is not None
    return head


def upgrade_to_head(url: str) -> None:
    """Run ``alembic upgrade head`` on ``url`` (the only way the schema is created).

    Several web processes starting at once on one database take turns (a lock held while
    migrating): the first migrates, the others find the schema at head.
    """
    from alembic import command

    from app.core.leadership import migration_lock

    with migration_lock(url):
        command.upgrade(alembic_config(url), "head")


@contextmanager
def session_scope(factory: sessionmaker[Session]) -> Iterator[Session]:
    """A session committed on success and rolled back on error."""
    session = factory()
    try:
        yield session
        session.commit()
    except BaseException:
        session.rollback()
        raise
    finally:
        session.close()

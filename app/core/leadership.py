"""Which of several web processes supervises the trials: one lock that only one can hold.

Any number of web processes may serve pages from one database (``uvicorn --workers N``, or
several ``dualguide serve`` on one PostgreSQL); exactly one of them may start, reap and
restart trial workers, or two would run the same trial. The supervisor of each process
asks its ``SupervisionLock`` every tick; the one that holds it supervises, the others
stand by and take it when it is freed.

- PostgreSQL: a session advisory lock (``pg_try_advisory_lock``) on a connection of its
  own. It is released by the database the moment that connection ends, so a supervising
  process that is killed (SIGKILL, OOM) hands over within a standby's next tick; a lost
  connection also means a lost lock, so the holder checks it is still connected.
- SQLite: an exclusive ``flock`` on ``<data_dir>/supervisor.lock`` (SQLite's database is a
  file of one machine; the kernel drops the lock when the process dies).
"""

from __future__ import annotations

import fcntl
import hashlib
import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Protocol

log = logging.getLogger("dualguide.leadership")

# One 64-bit key for "supervises this database" (advisory locks are per database).
ADVISORY_KEY = int.from_bytes(hashlib.sha256(b"dualguide.supervisor").digest()[:8], "big") - (
    1 << 63
)


MIGRATION_KEY = ADVISORY_KEY + 1  # held (blocking) while one process migrates the schema


class SupervisionLock(Protocol):
    """Held by at most one process of a database at a time."""

    def acquire(self) -> bool:
        """Take the lock if free (never blocks); True while this process holds it."""
        ...

    def release(self) -> None:
        """Give the lock up (a standby takes it on its next try)."""
        ...


class FileLock:
    """``flock`` on a file beside a SQLite database (one machine)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fd: int | None = None

    def acquire(self) -> bool:
        if self._fd is not None:
            return True
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return False
        self._fd = fd
        return True

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the only descriptor drops the flock
            self._fd = None


def _conninfo(url: str) -> str:
    """libpq's conninfo for a SQLAlchemy PostgreSQL URL (any driver suffix)."""
    from sqlalchemy.engine import make_url

    return make_url(url).set(drivername="postgresql").render_as_string(hide_password=False)


class AdvisoryLock:
    """A PostgreSQL session advisory lock on a dedicated autocommit connection."""

    def __init__(self, url: str, key: int = ADVISORY_KEY) -> None:
        self.conninfo = _conninfo(url)
        self.key = key
        self._con: Any = None

    def acquire(self) -> bool:
        import psycopg

        if self._con is not None:
            try:
                self._con.execute("SELECT 1")
                return True
            except psycopg.Error:  # the connection, and with it the lock, is gone
                log.warning("lost the supervision lock's connection")
                self._close()
                return False
        try:
            con = psycopg.connect(
                self.conninfo,
                autocommit=True,
                connect_timeout=5,
                application_name=f"dualguide supervisor {os.getpid()}",
                keepalives=1,
                keepalives_idle=5,
                keepalives_interval=2,
                keepalives_count=3,
            )
        except psycopg.Error as exc:
            log.warning("cannot reach the database for the supervision lock: %s", exc)
            return False
        got = con.execute("SELECT pg_try_advisory_lock(%s)", (self.key,)).fetchone()[0]
        if not got:
            con.close()
            return False
        self._con = con
        return True

    def release(self) -> None:
        if self._con is not None:
            try:
                self._con.execute("SELECT pg_advisory_unlock(%s)", (self.key,))
            except Exception:  # closing below drops it anyway
                pass
            self._close()

    def _close(self) -> None:
        try:
            self._con.close()
        except Exception:
            pass
        self._con = None


def supervision_lock(database_url: str, data_dir: Path) -> SupervisionLock:
    """The lock for this database: advisory on PostgreSQL, a file lock beside SQLite."""
    if database_url.startswith("postgresql"):
        return AdvisoryLock(database_url)
    return FileLock(data_dir / "supervisor.lock")


@contextmanager
def migration_lock(database_url: str) -> Iterator[None]:
    """Held while the schema is migrated, so processes starting together migrate in turn.

    PostgreSQL: a blocking advisory lock; a SQLite file: ``flock`` on ``<file>.migrate-lock``.
    """
    if database_url.startswith("postgresql"):
        import psycopg

        with psycopg.connect(_conninfo(database_url), autocommit=True) as con:
            con.execute("SELECT pg_advisory_lock(%s)", (MIGRATION_KEY,))
            try:
                yield
            finally:
                con.execute("SELECT pg_advisory_unlock(%s)", (MIGRATION_KEY,))
        return
    from sqlalchemy.engine import make_url

    database = make_url(database_url).database if database_url.startswith("sqlite") else None
    if not database or database == ":memory:":
        yield
        return
    fd = os.open(f"{database}.migrate-lock", os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)

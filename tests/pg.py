"""The test database: SQLite files by default, a throwaway PostgreSQL cluster with ``--db postgresql``.

The server suite runs against both (DESIGN.md "Scale-out"): ``pytest --db postgresql``
starts one PostgreSQL cluster per session (Debian's ``postgresql`` package, as
``scripts/dev.sh test`` installs it; trust authentication, listening on 127.0.0.1 and a
socket in its own folder) and gives every data folder a fresh database of its own, so a
test sees only its own rows, as it does with a SQLite file per data folder.

- ``url_for(data_dir)``: the database URL a server on ``data_dir`` uses in this session's
  mode (``sqlite:///<data_dir>/dualguide.db``, or a new PostgreSQL database).
- ``connect(path)``: a connection like ``sqlite3.connect(path)`` (``execute(sql, params)``
  with ``?`` placeholders, ``fetchone``/``fetchall``, ``commit``, ``close``) to the database
  of a data folder, or of the data folder holding the ``dualguide.db`` file ``path``.
- ``connect_url(url)``: the same for a PostgreSQL database given by URL.
- ``PgCluster``: the cluster itself (``start``, ``create_database``, ``stop``), for tests
  that need one whatever the mode (several web processes on one PostgreSQL).

PostgreSQL refuses to run as root: as root the cluster runs as the ``postgres`` user
(``runuser``), in a folder that user owns.
"""

from __future__ import annotations

import atexit
import glob
import itertools
import os
import shutil
import socket
import sqlite3
import subprocess
import tempfile
from pathlib import Path
from typing import Any

MODE_ENV = "DUALGUIDE_TEST_DB"  # "sqlite" (default) or "postgresql"; set from pytest --db


def postgres_bin() -> Path:
    """The folder of Debian's PostgreSQL server programs (newest major version)."""
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/pg_ctl"), key=_major)
    if not found:
        raise RuntimeError(
            "PostgreSQL is not installed: run `bash scripts/dev.sh test` (it installs Debian's "
            "postgresql) or `apt-get install postgresql`"
        )
    return Path(found[-1]).parent


def _major(path: str) -> int:
    return int(Path(path).parent.parent.name)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


class PgCluster:
    """A throwaway PostgreSQL cluster on 127.0.0.1 (user ``dg``, trust authentication)."""

    def __init__(self) -> None:
        self.root = Path(tempfile.mkdtemp(prefix="dg-pg-"))
        self.data = self.root / "data"
        self.port = _free_port()
        self._as_root = os.geteuid() == 0
        self._names = itertools.count()
        self.started = False

    def _run(self, *args: str) -> None:
        cmd = [str(a) for a in args]
        if self._as_root:
            cmd = ["runuser", "-u", "postgres", "--", *cmd]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{done.stdout}\n{done.stderr}")

    def start(self) -> PgCluster:
        """initdb and start the server (about 3 s); fsync off, as the data is thrown away."""
        if self._as_root:
            shutil.chown(self.root, "postgres", "postgres")
        binary = postgres_bin()
        self._run(binary / "initdb", "-D", self.data, "-A", "trust", "-U", "dg", "-E", "UTF8")
        options = f"-k {self.root} -h 127.0.0.1 -p {self.port} -c fsync=off -c max_connections=300"
        self._run(
            binary / "pg_ctl",
            "-D",
            self.data,
            "-l",
            self.root / "log",
            "-o",
            options,
            "-w",
            "start",
        )
        self.started = True
        return self

    def url(self, database: str = "postgres") -> str:
        """The SQLAlchemy URL of ``database`` on this cluster."""
        return f"postgresql+psycopg://dg@127.0.0.1:{self.port}/{database}"

    def create_database(self, prefix: str = "dg") -> str:
        """A new empty database; returns its URL."""
        import psycopg

        name = f"{prefix}_{next(self._names)}"
        with psycopg.connect(_conninfo(self.url()), autocommit=True) as con:
            con.execute(f'CREATE DATABASE "{name}"')
        return self.url(name)

    def stop(self) -> None:
        """Stop the server (immediate) and remove its folder."""
        if self.started:
            try:
                self._run(postgres_bin() / "pg_ctl", "-D", self.data, "-m", "immediate", "stop")
            except RuntimeError:
                pass
            self.started = False
        shutil.rmtree(self.root, ignore_errors=True)


def _conninfo(url: str) -> str:
    """psycopg's conninfo for a SQLAlchemy ``postgresql+psycopg://`` URL."""
    return url.replace("postgresql+psycopg://", "postgresql://", 1)


_cluster: PgCluster | None = None
_urls: dict[str, str] = {}


def mode() -> str:
    """This session's database: "sqlite" or "postgresql"."""
    return os.environ.get(MODE_ENV, "sqlite")


def session_cluster() -> PgCluster:
    """The session's cluster, started on first use and stopped at exit."""
    global _cluster
    if _cluster is None:
        _cluster = PgCluster().start()
        atexit.register(shutdown)
    return _cluster


def shutdown() -> None:
    """Stop the session's cluster, if one was started."""
    global _cluster
    if _cluster is not None:
        _cluster.stop()
        _cluster = None
        _urls.clear()


def url_for(data_dir: Path | str) -> str:
    """The database URL of a server on ``data_dir`` (one PostgreSQL database per folder)."""
    data_dir = Path(data_dir).resolve()
    if mode() != "postgresql":
        return f"sqlite:///{data_dir / 'dualguide.db'}"
    key = str(data_dir)
    if key not in _urls:
        _urls[key] = session_cluster().create_database()
    return _urls[key]


class _PgConnection:
    """``sqlite3``-like face of a psycopg connection (``?`` placeholders, autocommit)."""

    def __init__(self, url: str) -> None:
        import psycopg

        self._con = psycopg.connect(_conninfo(url), autocommit=True)

    def execute(self, sql: str, params: tuple | list = ()) -> Any:
        return self._con.execute(sql.replace("?", "%s"), tuple(params))

    def commit(self) -> None:
        """Nothing: every statement commits (autocommit)."""

    def close(self) -> None:
        self._con.close()


def connect_url(url: str) -> Any:
    """A ``sqlite3``-like connection to the PostgreSQL database at ``url``."""
    return _PgConnection(url)


def connect(path: Path | str, timeout: float = 30) -> Any:
    """A connection to a data folder's database (``path``: the folder or its ``dualguide.db``)."""
    path = Path(path)
    data_dir = path.parent if path.suffix == ".db" else path
    if mode() != "postgresql":
        return sqlite3.connect(data_dir / "dualguide.db", timeout=timeout)
    return _PgConnection(url_for(data_dir))

"""The data folder is 0700 and the database and secret files 0600 (under the
usual umask ``dualguide.db`` would be world-readable).

Against ``dualguide serve`` on loopback, started on a fresh folder and on one made
world-readable before. On PostgreSQL (``--db postgresql``) the folder holds no database
file: the folder and the secret are checked.
"""

from __future__ import annotations

import os
import stat

from experimenter_login import add_experimenter, logged_in

from tests import pg


def _mode(path) -> int:  # noqa: ANN001
    return stat.S_IMODE(os.stat(path).st_mode)


def test_database_and_data_folder_are_private(tmp_path, live_server) -> None:
    old = os.umask(0o022)  # the usual umask: files 0644, folders 0755 unless made private
    try:
        data = tmp_path / "data"
        server = live_server(data)
        assert _mode(data) == 0o700
        sqlite = pg.mode() == "sqlite"
        for name in ("dualguide.db", "secret_key") if sqlite else ("secret_key",):
            assert _mode(data / name) == 0o600, name
        add_experimenter(data, "exp", "password1")
        with logged_in(server.url, "exp", "password1") as admin:  # writes: the WAL exists
            admin.post("/admin/api/studies", json={"name": "m", "n_participants": 1})
        for extra in ("dualguide.db-wal", "dualguide.db-shm"):
            if (data / extra).exists():
                assert _mode(data / extra) & 0o077 == 0, extra
        server.stop()

        # an existing folder and database left readable by others are made private
        shared = tmp_path / "shared"
        shared.mkdir(mode=0o755)
        (shared / "dualguide.db").touch(mode=0o644)
        os.chmod(shared, 0o755)
        os.chmod(shared / "dualguide.db", 0o644)
        live_server(shared)
        assert _mode(shared) == 0o700
        assert _mode(shared / "dualguide.db") == (0o600 if sqlite else 0o644)  # (not its database)
    finally:
        os.umask(old)

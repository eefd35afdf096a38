"""The migration of the admin role, the trusted-ids setting and a slot's browser and opening.

Run on a SQLite file and on a PostgreSQL database (whatever the session's mode): rows
made before it keep working (nobody is an admin, no study trusts its ids, no slot has a
browser or an opening yet), and it goes down and up again.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from sqlalchemy import inspect, text

from tests.migrations import insert_participant, migrate, old_database

BEFORE, REVISION = "0004_evaluation", "0005_access"


@pytest.mark.parametrize("database", ["sqlite", "postgresql"])
def test_access_migration_keeps_old_rows_and_goes_down_and_up(tmp_path: Path, database) -> None:  # noqa: ANN001
    with old_database(tmp_path, database, "access", BEFORE) as (url, engine):
        with engine.begin() as con:
            con.execute(
                text(
                    "insert into experimenter (username, password_hash, created_at) "
                    "values ('old', 'x', CURRENT_TIMESTAMP)"
                )
            )
            con.execute(
                text(
                    "insert into study (name, task, guidance, instructions, seed, created_at) "
                    "values ('old', 'reaching-sim', 'evaluative', '', 0, CURRENT_TIMESTAMP)"
                )
            )
            study = con.execute(text("select id from study")).scalar_one()
            insert_participant(con, study)
        migrate(url, "upgrade", REVISION)
        with engine.connect() as con:
            assert con.execute(text("select is_admin from experimenter")).scalar_one() in (
                False,
                0,
            )
            assert con.execute(text("select trust_external_ids from study")).scalar_one() in (
                False,
                0,
            )
            row = con.execute(text("select recruit_browser, opened_at from participant")).one()
            assert tuple(row) == (None, None)
        with engine.begin() as con:  # the new columns take values
            con.execute(text("update experimenter set is_admin = :t"), {"t": True})
            con.execute(text("update participant set recruit_browser = :b"), {"b": "a" * 64})
        migrate(url, "downgrade", BEFORE)
        engine.dispose()
        columns = {c["name"] for c in inspect(engine).get_columns("participant")}
        assert "recruit_browser" not in columns and "opened_at" not in columns
        assert "is_admin" not in {c["name"] for c in inspect(engine).get_columns("experimenter")}
        migrate(url, "upgrade", "head")
        engine.dispose()
        with engine.connect() as con:
            assert con.execute(text("select username from experimenter")).scalar_one() == "old"
            assert con.execute(text("select is_admin from experimenter")).scalar_one() in (
                False,
                0,
            )

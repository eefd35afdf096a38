"""The migration that stores a condition's budget and parameters once.

Run on a SQLite file and on a PostgreSQL database (whatever the session's mode): a
condition stored with some of its parameters left out gets the defaults of its task and
algorithm, a trial reads its budget from its condition, and it goes down and up again.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from sqlalchemy import inspect, text

from learners import catalog
from tests.migrations import insert_participant, migrate, old_database

BEFORE, REVISION = "0006_study_names", "0007_budget_once"


def _old_rows(con) -> None:  # noqa: ANN001
    """A Reaching-Sim study with a DREF condition that stored only k, one participant and
    one trial of 7 steps (the budget a trial held itself before the migration)."""
    con.execute(
        text(
            "insert into study (name, task, guidance, instructions, seed, created_at, "
            "trust_external_ids) values "
            "('old', 'reaching-sim', 'evaluative', '', 0, CURRENT_TIMESTAMP, false)"
        )
    )
    study = con.execute(text("select id from study")).scalar_one()
    con.execute(
        text(
            'insert into condition (study_id, "index", label, algo, budget, params) '
            "values (:s, 0, 'DREF', 'dref', 7, :p)"
        ),
        {"s": study, "p": json.dumps({"k": 3})},
    )
    condition = con.execute(text("select id from condition")).scalar_one()
    participant = insert_participant(con, study)
    con.execute(
        text(
            "insert into trial (participant_id, condition_id, position, status, steps_done, "
            "total_steps, restarts) values (:p, :c, 0, 'pending', 0, 7, 0)"
        ),
        {"p": participant, "c": condition},
    )


@pytest.mark.parametrize("database", ["sqlite", "postgresql"])
def test_budget_migration_completes_params_and_goes_down_and_up(tmp_path: Path, database) -> None:  # noqa: ANN001
    with old_database(tmp_path, database, "budget", BEFORE) as (url, engine):
        with engine.begin() as con:
            _old_rows(con)
        migrate(url, "upgrade", REVISION)
        engine.dispose()
        assert "total_steps" not in {c["name"] for c in inspect(engine).get_columns("trial")}
        with engine.connect() as con:
            params = con.execute(text("select params from condition")).scalar_one()
        params = json.loads(params) if isinstance(params, str) else params
        expected = catalog.resolve_params("evaluative", "reaching-sim", "dref", {"k": 3})
        assert params == expected and params["k"] == 3 and set(params) > {"k"}
        migrate(url, "downgrade", BEFORE)
        engine.dispose()
        with engine.connect() as con:  # the trial's own budget is back, from its condition
            assert con.execute(text("select total_steps from trial")).scalar_one() == 7
        migrate(url, "upgrade", "head")
        engine.dispose()
        with engine.connect() as con:
            assert con.execute(text("select budget from condition")).scalar_one() == 7

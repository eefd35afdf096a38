"""The server's database by URL: SQLite by default, PostgreSQL (``postgresql+psycopg://``).

The session's mode (``pytest --db postgresql``) is the database every server fixture
uses; the migration test runs on a PostgreSQL cluster in either mode, so the schema's
Alembic history is checked on both databases in every run.
"""

from __future__ import annotations

import threading
from datetime import UTC
from pathlib import Path

from sqlalchemy import inspect, text

from app.db import make_engine, make_sessionmaker, upgrade_to_head
from app.models import Participant
from app.services.studies import StudySpec, create_study
from tests import pg


def test_servers_of_this_session_use_its_database(tmp_path: Path, app_study) -> None:
    with app_study(tmp_path, "which-db", 1, max_concurrent_learners=1) as (client, tokens, web):
        assert web.state.engine.dialect.name == pg.mode()
        assert client.get(f"/p/{tokens[0]}/api/state").json()["phase"] == "instructions"
    # a PostgreSQL server keeps no SQLite file beside its clips
    assert (tmp_path / "dualguide.db").exists() == (pg.mode() == "sqlite")


def test_alembic_migrates_postgresql_and_the_models_round_trip(tmp_path: Path) -> None:
    url = pg.session_cluster().create_database("migrate")
    upgrade_to_head(url)
    upgrade_to_head(url)  # a second start finds the schema at head and changes nothing
    engine = make_engine(url)
    try:
        assert engine.dialect.name == "postgresql"
        names = set(inspect(engine).get_table_names())
        assert {"study", "condition", "participant", "trial", "query", "response"} <= names
        with engine.connect() as con:
            head = con.execute(text("select version_num from alembic_version")).scalar_one()
        from app.db import migration_head

        assert head == migration_head()
        sessions = make_sessionmaker(engine)
        with sessions() as db:
            study = create_study(db, StudySpec(name="pg", n_participants=6))
            db.commit()
            orders = [p.order for p in study.participants]
        with sessions() as db:
            stored = db.query(Participant).order_by(Participant.number).all()
            # JSON columns and aware timestamps come back as written
            assert [p.order for p in stored] == orders and len(set(map(tuple, orders))) == 6
            assert stored[0].created_at.tzinfo is not None
            assert stored[0].created_at.utcoffset() == UTC.utcoffset(None)
    finally:
        engine.dispose()


def test_processes_starting_together_migrate_in_turn(tmp_path: Path) -> None:
    """Several web processes started at once on one new database: each finds it at head."""
    urls = [pg.session_cluster().create_database("together"), f"sqlite:///{tmp_path / 'x.db'}"]
    for url in urls:
        errors: list[BaseException] = []

        def migrate(url: str = url, errors: list = errors) -> None:
            try:
                upgrade_to_head(url)
            except BaseException as exc:  # noqa: BLE001 (reported below)
                errors.append(exc)

        threads = [threading.Thread(target=migrate) for _ in range(3)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(timeout=120)
        # (without the lock the three deadlock on PostgreSQL: hung threads fail here)
        assert not errors and not any(t.is_alive() for t in threads), errors
        engine = make_engine(url)
        try:
            assert "stored_clip" in inspect(engine).get_table_names()
        finally:
            engine.dispose()

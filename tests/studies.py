"""Studies made and read directly in a data folder's database, for tests of a server on it.

from tests.studies import dref_study, trial_row
(token,) = dref_study(data, "crash", budget=8, labels=("A", "B", "C"))
status, pid = trial_row(sqlite3.connect(db_file), token, 0, "t.status, t.worker_pid")
"""

from __future__ import annotations

import sqlite3
from collections.abc import Callable, Sequence
from pathlib import Path

from sqlalchemy.orm import Session


def dref_study(
    data_dir: Path,
    name: str,
    budget: int,
    participants: int = 1,
    labels: Sequence[str] = ("A",),
) -> list[str]:
    """A study whose conditions all run DREF (one per label, ``budget`` steps each) in the
    data folder's database, brought to the schema's head first: the participants' tokens."""
    from app.core.config import Settings
    from app.db import make_engine, make_sessionmaker, upgrade_to_head
    from app.services.studies import ConditionSpec, StudySpec, create_study

    settings = Settings(data_dir=data_dir).resolved()
    upgrade_to_head(settings.database_url)
    spec = StudySpec(
        name=name,
        conditions=[ConditionSpec(label=label, algo="dref", budget=budget) for label in labels],
        n_participants=participants,
    )
    with make_sessionmaker(make_engine(settings.database_url))() as db:
        tokens = [p.token for p in create_study(db, spec).participants]
        db.commit()
    return tokens


def trial_row(db: sqlite3.Connection, token: str, position: int, columns: str) -> tuple:
    """``columns`` (SQL over the trial ``t``) of the trial at ``position`` of the participant
    with link token ``token``."""
    return db.execute(
        f"select {columns} from trial t join participant p on p.id = t.participant_id"
        " where p.token = ? and t.position = ?",
        (token, position),
    ).fetchone()


def leased_trial(sessions: Callable[[], Session], name: str) -> int:
    """A study ``name`` of one participant whose first trial runs under the worker lease
    ``"lease"`` (as a worker's would), committed: that trial's id."""
    from app.services.studies import StudySpec, create_study

    with sessions() as db:
        study = create_study(db, StudySpec(name=name, budget=20, n_participants=1))
        trial = study.participants[0].trials[0]
        trial.status, trial.worker_token = "running", "lease"
        db.commit()
        return trial.id


def evaluative_query(sessions: Callable[[], Session], trial_id: int) -> int:
    """An evaluative query (seq 0, clip ``x.mp4``) added to the trial, committed: its id."""
    from app.models import Query

    with sessions() as db:
        query = Query(trial_id=trial_id, seq=0, kind="evaluative", clip_path="x.mp4")
        db.add(query)
        db.commit()
        return query.id


def answer_when_stored(
    sessions: Callable[[], Session],
    trial_id: int,
    seq: int,
    answer: int,
    key: str = "A",
    timeout_s: float = 20.0,
) -> int | None:
    """As a web process: commit ``answer`` to the trial's query ``seq`` once it is stored;
    that query's id (None if it was not stored within ``timeout_s``)."""
    import time

    from sqlalchemy import select

    from app.models import Query, Response

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with sessions() as db:
            query = db.scalar(select(Query).where(Query.trial_id == trial_id, Query.seq == seq))
            if query is not None:
                db.add(Response(query_id=query.id, answer=answer, key=key))
                db.commit()
                return query.id
        time.sleep(0.02)
    return None

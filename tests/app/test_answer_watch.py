"""A waiting worker picks up an answer as soon as it is committed (SQLite's data_version).

The worker's answer poll (``answer_poll_s``) is set to 5 s here: an answer committed by
another connection (the web process) must still end the wait well before that, because
the worker watches ``PRAGMA data_version`` (``CommitWatch``) and reads only on a change.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

from app.db import make_engine, make_sessionmaker, upgrade_to_head
from app.models import Response
from app.workers.web_teacher import CommitWatch, WebTeacher
from tests.studies import evaluative_query, leased_trial


def _trial_with_query(url: str) -> tuple[int, int]:
    sessions = make_sessionmaker(make_engine(url))
    trial_id = leased_trial(sessions, "watch")
    return trial_id, evaluative_query(sessions, trial_id)


def test_an_answer_committed_elsewhere_ends_the_wait_long_before_the_poll(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'watch.db'}"
    upgrade_to_head(url)
    trial_id, query_id = _trial_with_query(url)
    worker = make_sessionmaker(make_engine(url))  # the worker's own engine
    teacher = WebTeacher(worker, trial_id, "lease", tmp_path, renderer=None, poll_s=5.0)
    web = make_sessionmaker(make_engine(url))  # the web process's engine: other connections
    answered: list[float] = []
    reads = [0]

    def counted():  # noqa: ANN202 (the worker's sessions, counted: one per database read)
        reads[0] += 1
        return worker()

    counted.kw = worker.kw  # (where CommitWatch finds the engine)
    teacher.sessions = counted

    def answer() -> None:
        answered.append(time.monotonic())  # (before the commit: the wait may end at once)
        with web() as db:
            db.add(Response(query_id=query_id, answer=1, key="u"))
            db.commit()

    timer = threading.Timer(0.4, answer)
    timer.start()
    started = time.monotonic()
    assert teacher._wait(query_id) == 1
    ended = time.monotonic()
    timer.join()
    assert ended - started > 0.35  # it did wait for the answer
    assert ended - answered[0] < 2.0  # picked up at the commit, not at the 5 s poll
    # read at the start and after the commit, not at every 10 ms look (about 40 here)
    assert reads[0] <= 4


def test_the_commit_watch_sees_other_connections_commits_only() -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{tmp}/w.db"
        engine = make_engine(url)
        with engine.begin() as conn:
            conn.exec_driver_sql("create table t (x)")
        watch = CommitWatch.of(make_sessionmaker(engine))
        assert watch is not None
        watch.changed()  # the first look
        assert watch.changed() is False  # nothing committed since
        with engine.begin() as conn:
            conn.exec_driver_sql("insert into t values (1)")
        assert watch.changed() is True
        assert watch.changed() is False
        engine.dispose()
    postgres = make_sessionmaker(make_engine("postgresql+psycopg://nobody@127.0.0.1:1/none"))
    assert CommitWatch.of(postgres) is None  # no such pragma there: the worker polls

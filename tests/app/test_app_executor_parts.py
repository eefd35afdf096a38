"""The Ray executor's parts that need no Ray: answers by call, clips and checkpoints in the database.

A trial on another machine gets its answer from a call (``AnswerInbox``), not a poll of the
database; its clips and checkpoints travel through the database (``StoredClip``,
``StoredCheckpoint``). These run on the session's database (SQLite, or PostgreSQL with
``--db postgresql``); the two-node test (``test_app_ray_executor.py``) runs them together.
"""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

from experimenter_login import login

from app.db import make_engine, make_sessionmaker, upgrade_to_head
from app.models import Query, StoredCheckpoint, StoredClip, Trial
from app.workers.executor import AnswerInbox, RemoteTrial, make_executor
from app.workers.web_teacher import WebTeacher
from tests import pg
from tests.studies import evaluative_query, leased_trial


def _one_trial(tmp_path: Path):  # noqa: ANN202
    url = pg.url_for(tmp_path)
    upgrade_to_head(url)
    sessions = make_sessionmaker(make_engine(url))
    return sessions, leased_trial(sessions, "parts")


def test_an_answer_by_call_ends_the_wait_without_a_database_read(tmp_path: Path) -> None:
    sessions, trial_id = _one_trial(tmp_path)
    query_id = evaluative_query(sessions, trial_id)
    inbox = AnswerInbox(recheck_s=60.0)  # the database would be read again only after 60 s
    teacher = WebTeacher(sessions, trial_id, "lease", tmp_path, renderer=None, inbox=inbox)
    threading.Timer(0.3, inbox.deliver, args=(query_id, -1)).start()
    started = time.monotonic()
    assert teacher._wait(query_id) == -1  # no response row exists: it came by call
    assert 0.25 < time.monotonic() - started < 5.0
    inbox.deliver(query_id + 1, 1)  # an answer that came before its wait is kept
    assert inbox.take(query_id + 1) == 1 and inbox.take(query_id + 1) is None


def test_checkpoint_folder_goes_through_the_database_to_another_machine(tmp_path: Path) -> None:
    sessions, trial_id = _one_trial(tmp_path)
    here = tmp_path / "node-a" / "checkpoints"
    (here / "sub").mkdir(parents=True)
    (here / "learner.zip").write_bytes(b"\x00weights" * 1000)
    (here / "sub" / "state.json").write_text('{"queries": 3}')
    save = RemoteTrial.checkpoint_saver(sessions, trial_id, here)
    save(3)
    with sessions() as db:
        first = db.get(StoredCheckpoint, trial_id).saved_at
    save(4)  # nothing changed since: not stored again
    with sessions() as db:
        assert db.get(StoredCheckpoint, trial_id).saved_at == first
    there = tmp_path / "node-b" / "checkpoints"
    there.mkdir(parents=True)
    assert RemoteTrial.restore_checkpoint(sessions, trial_id, there)
    assert (there / "learner.zip").read_bytes() == b"\x00weights" * 1000
    assert (there / "sub" / "state.json").read_text() == '{"queries": 3}'
    # a folder that has a checkpoint already keeps it
    assert not RemoteTrial.restore_checkpoint(sessions, trial_id, there)


def test_a_clip_drawn_elsewhere_is_served_from_the_database(tmp_path: Path, app_study) -> None:
    with app_study(tmp_path, "clips", 1, max_concurrent_learners=1) as (client, tokens, web):
        assert make_executor(web.state.settings).name == "local"  # the default
        token = tokens[0]
        client.post(f"/p/{token}/api/start")
        deadline = time.monotonic() + 60
        query = None
        while query is None and time.monotonic() < deadline:
            query = client.get(f"/p/{token}/api/state").json()["query"]
            time.sleep(0.1)
        assert query is not None
        with web.state.sessions() as db:
            row = db.get(Query, query["id"])
            file = web.state.settings.clips_dir / row.clip_path
            data = file.read_bytes()
            file.unlink()  # as on a web server that shares no folder with the worker
            assert client.get(query["clips"][0]).status_code == 404
            RemoteTrial.store_clip(db, row.clip_path, _write(tmp_path / "c.mp4", data))
            db.commit()
        served = client.get(query["clips"][0])
        assert served.status_code == 200 and served.content == data
        assert served.headers["content-type"] == "video/mp4"
        with web.state.sessions() as db:
            node = db.get(Trial, row.trial_id).worker_node
            assert node == socket.gethostname()
            assert db.get(StoredClip, row.clip_path) is not None
        # the dashboard says how many learners run and where
        login(client, "exp", "password1")
        learners = client.get("/admin/api/studies/1/progress").json()["learners"]
        assert learners == {"running": 1, "where": {node: 1}}


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path

"""A trial counts as done before its final evaluation; the evaluation's metrics follow.

In-process app with its real supervisor and worker processes (TEST-ONLY learners,
``tests/app/deferred_eval_learners.py``: the scripted learner, whose final evaluation
waits for a file the test creates). Measured in the browser (``bench.browser_wait``), the
evaluation was most of the wait between a participant's last answer and the trial-done
page: now the participant sees that page and the next trial starts while the worker
evaluates, niced below the others; the supervisor leaves that worker running, and runs
the evaluation again in a new worker when that one is killed first.
"""

from __future__ import annotations

import csv
import io
import os
import signal
import sqlite3
import time
from pathlib import Path

from tests.app.deferred_eval_learners import FINAL, GATE
from tests.polling import pid_alive as _alive
from tests.polling import supervisor_ticks, wait_until
from tests.studies import trial_row

FACTORY = str(Path(__file__).with_name("deferred_eval_learners.py"))


def _row(db: sqlite3.Connection, token: str, position: int) -> tuple:
    columns = "t.id, t.status, t.final_return, t.final_success, t.worker_pid, t.evaluation_pending"
    return trial_row(db, token, position, columns)


def _rerun_stores_the_metrics(db, token: str, trial_id: int, data, dead_pid: int) -> None:  # noqa: ANN001
    """A new worker takes the evaluation up; released, it stores the metrics."""
    wait_until(lambda: (_row(db, token, 0)[4] or dead_pid) != dead_pid, timeout=60)
    rerun_pid = _row(db, token, 0)[4]
    assert _alive(rerun_pid)
    assert _row(db, token, 0)[1] == "done" and _row(db, token, 0)[5] == 1
    (data / "checkpoints" / str(trial_id) / GATE).touch()
    wait_until(lambda: _row(db, token, 0)[5] == 0, timeout=60)
    assert _row(db, token, 0)[1:4] == ("done", *FINAL)


def _first_trial_to_done(client, data: Path, token: str) -> tuple:  # noqa: ANN001
    """Answer the first trial's two queries: (a connection to the data folder's database,
    the trial's ``_row`` once it is done, its evaluation pending)."""
    db = sqlite3.connect(data / "dualguide.db", isolation_level=None)
    assert client.post(f"/p/{token}/api/start").status_code == 200
    answered = 0
    while client.get(f"/p/{token}/api/state").json()["phase"] == "trial":
        query = client.get(f"/p/{token}/api/state").json()["query"]
        if query:
            res = client.post(f"/p/{token}/api/answer", json={"query_id": query["id"], "key": "U"})
            answered += res.status_code == 200
        time.sleep(0.02)
    assert answered == 2
    assert client.get(f"/p/{token}/api/state").json()["phase"] == "trial_done"
    row = _row(db, token, 0)
    assert row[1] == "done" and row[5] == 1, row  # (status, evaluation_pending)
    return db, row


def test_the_trial_is_done_before_its_evaluation_and_gets_the_metrics_after(
    tmp_path, app_study
) -> None:  # noqa: ANN001
    # one worker slot: the next trial can start only if the evaluating worker leaves it
    study = app_study(tmp_path, "deferred", 1, learner_factory=FACTORY, max_concurrent_learners=1)
    with study as (client, (token,), web):
        db, (trial_id, _, final_return, final_success, pid, _) = _first_trial_to_done(
            client, tmp_path, token
        )
        assert final_return is None and final_success is None
        # the next trial's worker runs while this one's worker evaluates
        wait_until(lambda: _row(db, token, 1)[1] == "running" and _row(db, token, 1)[4])
        supervisor_ticks(web.state.supervisor)  # its chances: the evaluating worker is left
        assert _alive(pid), "the supervisor stopped a worker during its final evaluation"
        assert _row(db, token, 0)[2] is None
        gate = tmp_path / "checkpoints" / str(trial_id) / GATE
        assert gate.parent.is_dir()
        gate.touch()
        wait_until(lambda: _row(db, token, 0)[2] is not None)
        _, status, final_return, final_success, _, pending = _row(db, token, 0)
        assert status == "done" and pending == 0
        assert (final_return, final_success) == FINAL
        wait_until(lambda: not _alive(pid))
        # the metrics are in the trials export
        from experimenter_login import login

        login(client, "exp", "password1")
        study_id = db.execute("select id from study").fetchone()[0]
        export = client.get(f"/admin/studies/{study_id}/export/trials.csv").text
        rows = list(csv.DictReader(io.StringIO(export)))
        assert float(rows[0]["final_return"]) == FINAL[0]


def test_an_evaluation_whose_worker_is_killed_runs_again_in_a_new_worker(
    tmp_path, app_study
) -> None:  # noqa: ANN001
    with app_study(tmp_path, "rerun", 1, learner_factory=FACTORY) as (client, (token,), _):
        db, (trial_id, _, _, _, pid, _) = _first_trial_to_done(client, tmp_path, token)
        os.kill(pid, signal.SIGKILL)  # mid-evaluation (it waits on the gate)
        # a new worker takes the evaluation up from the trial's checkpoint
        _rerun_stores_the_metrics(db, token, trial_id, tmp_path, pid)
        restarts = db.execute("select restarts from trial where id = ?", (trial_id,)).fetchone()
        assert restarts == (1,)


def test_an_evaluation_cut_short_by_a_server_stop_runs_after_the_next_start(
    tmp_path, app_study
) -> None:  # noqa: ANN001
    from fastapi.testclient import TestClient

    from app.core.config import Settings
    from app.main import create_app
    from tests import pg

    with app_study(tmp_path, "stop", 1, learner_factory=FACTORY) as (client, (token,), _):
        db, (trial_id, _, _, _, pid, _) = _first_trial_to_done(client, tmp_path, token)
    # the server stopped (its supervisor stops every worker): the evaluation did not finish
    wait_until(lambda: not _alive(pid))
    assert _row(db, token, 0)[5] == 1 and _row(db, token, 0)[2] is None
    settings = Settings(
        data_dir=tmp_path, learner_factory=FACTORY, database_url=pg.url_for(tmp_path)
    )
    with TestClient(create_app(settings)):
        _rerun_stores_the_metrics(db, token, trial_id, tmp_path, pid)

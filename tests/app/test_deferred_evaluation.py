"""A trial counts as done before its final evaluation; the evaluation's metrics follow.

In-process app with its real supervisor and worker processes (TEST-ONLY learners,
``tests/app/deferred_eval_learners.py``: the scripted learner, whose final evaluation
waits for a file the test creates). Measured in the browser (``bench.browser_wait``), the
evaluation was most of the wait between a participant's last answer and the trial-done
page: now the participant sees that page and the next trial starts while the worker
evaluates, niced below the others, and the supervisor leaves that worker running.
"""

from __future__ import annotations

import csv
import io
import os
import sqlite3
import time
from pathlib import Path

from tests.app.deferred_eval_learners import GATE
from tests.polling import wait_until

FACTORY = str(Path(__file__).with_name("deferred_eval_learners.py"))


def _row(db: sqlite3.Connection, token: str, position: int) -> tuple:
    return db.execute(
        "select t.id, t.status, t.final_return, t.final_success, t.worker_pid"
        " from trial t join participant p on p.id = t.participant_id"
        " where p.token = ? and t.position = ?",
        (token, position),
    ).fetchone()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie is not alive
        return f.read().rsplit(")", 1)[1].split()[0] != "Z"


def test_the_trial_is_done_before_its_evaluation_and_gets_the_metrics_after(
    tmp_path, app_study
) -> None:  # noqa: ANN001
    with app_study(tmp_path, "deferred", 1, learner_factory=FACTORY) as (client, (token,), _):
        db = sqlite3.connect(tmp_path / "dualguide.db", isolation_level=None)
        assert client.post(f"/p/{token}/api/start").status_code == 200
        answered = 0
        while client.get(f"/p/{token}/api/state").json()["phase"] == "trial":
            query = client.get(f"/p/{token}/api/state").json()["query"]
            if query:
                res = client.post(
                    f"/p/{token}/api/answer", json={"query_id": query["id"], "key": "U"}
                )
                answered += res.status_code == 200
            time.sleep(0.02)
        assert answered == 2
        state = client.get(f"/p/{token}/api/state").json()
        assert state["phase"] == "trial_done"
        trial_id, status, final_return, final_success, pid = _row(db, token, 0)
        assert status == "done" and final_return is None and final_success is None
        # the next trial starts while this one's worker evaluates
        wait_until(lambda: _row(db, token, 1)[1] in ("queued", "running"))
        time.sleep(1.0)  # several supervisor ticks: the evaluating worker is left to run
        assert _alive(pid), "the supervisor stopped a worker during its final evaluation"
        assert _row(db, token, 0)[2] is None
        gate = tmp_path / "checkpoints" / str(trial_id) / GATE
        assert gate.parent.is_dir(), sorted(p.name for p in (tmp_path / "checkpoints").iterdir())
        gate.touch()
        wait_until(lambda: _row(db, token, 0)[2] is not None)
        _, status, final_return, final_success, _ = _row(db, token, 0)
        assert status == "done"
        assert final_return == 2.0 and final_success == 1.0  # both answers were "good"
        wait_until(lambda: not _alive(pid))
        # the metrics are in the trials export
        from experimenter_login import login

        login(client, "exp", "password1")
        study_id = db.execute("select id from study").fetchone()[0]
        export = client.get(f"/admin/studies/{study_id}/export/trials.csv").text
        rows = list(csv.DictReader(io.StringIO(export)))
        assert float(rows[0]["final_return"]) == 2.0

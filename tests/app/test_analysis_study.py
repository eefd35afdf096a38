"""The analysis of a study in a real database of the server (SQLite, or PostgreSQL with ``--db``).

The trials' outcomes are written into the database directly (no learner runs here: the
browser test with ``dualguide bot`` participants covers the real flow); the survey goes
through the server's own ``flow.submit_survey``.
"""

from __future__ import annotations

from collections.abc import Callable
from datetime import timedelta
from pathlib import Path

import pandas as pd
from experimenter_login import login
from typer.testing import CliRunner

import app.cli  # noqa: F401  (registers the commands)
from app.analysis.study_data import analyse_study, load_study
from app.cli._app import cli
from app.db import make_engine, make_sessionmaker, upgrade_to_head
from app.models import Query, Response, utcnow
from app.services import flow
from app.services.studies import StudySpec, create_study
from tests import pg

# Training time (s) and "no feedback" answers per condition: DREF is faster with fewer Y.
TIME = {"DREF": 100.0, "EF-50%": 160.0, "EF-25%": 150.0}
NO_FEEDBACK = {"DREF": 1, "EF-50%": 4, "EF-25%": 5}


def _fill_study(url: str) -> int:
    sessions = make_sessionmaker(make_engine(url))
    with sessions() as db:
        study = create_study(db, StudySpec(name="analysed", n_participants=7))
        labels = [c.label for c in study.conditions]
        assert sorted(labels) == sorted(TIME)
        for p in study.participants:
            finished = 3 if p.number < 6 else 1  # participant 7 stopped after one trial
            for trial in p.trials[:finished]:
                label = trial.condition.label
                start = utcnow()
                wobble = (p.number * 7 + trial.position * 3) % 11
                trial.started_at = start
                trial.finished_at = start + timedelta(seconds=TIME[label] + wobble)
                trial.status = "done"
                for seq in range(8):
                    q = Query(trial=trial, seq=seq, kind="evaluative")
                    db.add(q)
                    nfc = NO_FEEDBACK[label] + (p.number * (trial.position + 1)) % 3
                    answer = 0 if seq < nfc else 1
                    db.add(Response(query=q, answer=answer, key="Y" if answer == 0 else "U"))
            if finished == 3:
                p.phase = "survey"
                db.flush()
                ratings = [
                    flow.Rating(trial=t.position + 1, question=q, value=_rating(t, q, p.number))
                    for t in p.trials
                    for q in ("E", "I", "C")
                ]
                flow.submit_survey(db, p, flow.SurveySubmission(ratings=ratings))
            else:
                p.phase = "trial"
        db.commit()
        return study.id


def _rating(trial, question: str, number: int) -> int:
    best = trial.condition.label == "DREF"
    if question == "C":  # ease does not depend on the condition
        return 1 + (number + trial.position) % 5
    return min(5, (4 if best else 2) + (number * (trial.position + 2)) % 2)


def test_study_analysis_from_the_database(tmp_path: Path) -> None:
    url = pg.url_for(tmp_path)
    upgrade_to_head(url)
    study_id = _fill_study(url)
    with make_sessionmaker(make_engine(url))() as db:
        data = load_study(db, study_id)
    assert data.guidance == "evaluative" and len(data.participants) == 7
    report = analyse_study(data, extra=["answered"])
    by_key = {a.measure.key: a for a in report.analyses}
    assert list(by_key) == ["T", "NFC", "E", "I", "C", "answered"]

    t = by_key["T"]
    assert t.n_subjects == 6 and t.anova is not None and t.anova.df1 == 2 and t.anova.df2 == 10
    assert [s.condition for s in t.summaries] == data.conditions
    assert t.significant
    reasons = {e.subject: e.reason for e in t.exclusions}
    assert set(reasons) == {"7"}
    assert reasons["7"].endswith("(phase trial, 1 of 3 trials done)")
    assert "DREF leads to significantly less training time than" in report.sentences()[0]
    nfc = by_key["NFC"]
    assert nfc.anova is not None and nfc.significant
    assert "fewer \u201cno feedback\u201d responses" in " ".join(report.sentences())
    assert "DREF is significantly better than" in report.sentences()[2]
    # Every participant answered all 8 queries: no variance, said so rather than crashing.
    assert by_key["answered"].anova is None and "no error variance" in by_key["answered"].note

    assert len(report.order_checks) == 6
    assert report.order_checks[0].balanced  # 6 complete participants in the 6 orders
    assert report.order_checks[0].analysis.conditions == ["1st", "2nd", "3rd"]
    stats = report.statistics_frame()
    assert set(stats["analysis"]) == {"condition", "order"}


def test_cli_analyses_a_study_in_a_data_dir(tmp_path: Path) -> None:
    url = pg.url_for(tmp_path)
    upgrade_to_head(url)
    _fill_study(url)
    out = tmp_path / "stats.csv"
    result = CliRunner().invoke(
        cli,
        ["analyze", "--data-dir", str(tmp_path), "--study", "analysed", "--out", str(out)],
        env={"COLUMNS": "200", "DUALGUIDE_DATABASE_URL": url},
    )
    assert result.exit_code == 0, result.output
    assert "Total training time (T): There is a significant difference between three" in (
        result.output
    )
    assert "excluded 7: empty value for" in result.output
    stats = pd.read_csv(out)
    assert (stats.kind == "anova").sum() == 10  # 5 measures + 5 order checks
    missing = CliRunner().invoke(
        cli,
        ["analyze", "--data-dir", str(tmp_path), "--study", "nope"],
        env={"DUALGUIDE_DATABASE_URL": url},
    )
    assert missing.exit_code == 2 and "no study with id or name 'nope'" in missing.output


def _analysis_app(tmp_path: Path, fill: Callable[[str], int]):  # noqa: ANN202 (a FastAPI app)
    """The app without workers on a database ``fill`` makes a study in (its id), with the
    experimenter ``ana`` (password ``password123``): (app, database URL, study id)."""
    from app.core.config import Settings
    from app.main import create_app
    from app.services.studies import create_experimenter

    web = create_app(
        Settings(data_dir=tmp_path, database_url=pg.url_for(tmp_path)), start_workers=False
    )
    url = web.state.settings.database_url
    study_id = fill(url)
    with make_sessionmaker(make_engine(url))() as db:
        create_experimenter(db, "ana", "password123")
        db.commit()
    return web, url, study_id


def test_analysis_page_and_statistics_csv_need_a_login(tmp_path: Path) -> None:
    from fastapi.testclient import TestClient

    web, url, study_id = _analysis_app(tmp_path, _fill_study)
    with TestClient(web) as client:
        page = f"/admin/studies/{study_id}/analysis"
        anonymous = client.get(page, headers={"accept": "text/html"}, follow_redirects=False)
        assert anonymous.status_code == 303 and "/admin/login" in anonymous.headers["location"]
        assert client.get(page + "/statistics.csv").status_code == 401
        assert login(client, "ana", "password123", next="/admin").status_code == 200

        html = client.get(page).text
        assert "Total training time (T, trial metrics):</strong> There is a significant" in html
        assert html.count('<img class="chart"') == 5
        assert "participant 7: empty value for EF-50%" in html
        assert "Every condition appears equally often at every trial position." in html
        assert f'href="/admin/studies/{study_id}/analysis/statistics.csv?correction=holm"' in html

        csv = client.get(page + "/statistics.csv?correction=bonferroni")
        assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
        rows = pd.read_csv(__import__("io").StringIO(csv.text))
        assert set(rows.loc[rows.kind == "posthoc", "correction"]) == {"bonferroni"}
        assert client.get(page + "?correction=sidak").status_code == 422
        extra = client.get(page + "?extra=final_return&extra=steps")
        assert extra.status_code == 200 and 'id="measure-steps"' in extra.text
        assert "statistics.csv?correction=holm&amp;extra=final_return&amp;extra=steps" in extra.text
        unknown = client.get(page + "/statistics.csv?extra=nope")
        assert unknown.status_code == 422 and "no column 'nope'" in unknown.json()["detail"]
        assert client.get("/admin/studies/999/analysis.csv").status_code == 404
        missing = client.get("/admin/studies/999/analysis", headers={"accept": "text/html"})
        assert missing.status_code == 404 and "no study with id 999" in missing.text


def test_a_final_evaluation_still_running_is_given_as_the_reason(tmp_path: Path) -> None:
    # A trial is stored done before its final policy evaluation ends (the worker evaluates
    # after): an analysis of final_return run meanwhile leaves its participant out, and
    # says why instead of "3 of 3 trials done".
    url = pg.url_for(tmp_path)
    upgrade_to_head(url)
    study_id = _fill_study(url)
    sessions = make_sessionmaker(make_engine(url))
    with sessions() as db:
        from app.models import Participant, Trial

        for trial in db.query(Trial).all():
            if trial.status == "done":
                trial.final_return = 1.0 + trial.position + trial.participant.number % 3
        pending = (
            db.query(Trial)
            .join(Participant)
            .filter(Participant.number == 2, Trial.position == 1)
            .one()
        )
        pending.final_return, pending.evaluation_pending = None, True
        db.commit()
    with sessions() as db:
        data = load_study(db, study_id)
    report = analyse_study(data, extra=["final_return"])
    final = {a.measure.key: a for a in report.analyses}["final_return"]
    reasons = {e.subject: e.reason for e in final.exclusions}
    assert set(reasons) == {"3", "7"}
    assert "final evaluation of trial 2 still running" in reasons["3"]
    assert "still running" not in data.context["1"]


def _left_out_study(url: str) -> int:
    """The study of ``_fill_study`` with final returns; participant 3's trial 2 still being
    evaluated, participant 5 answering both catch queries wrong, participant 7 incomplete."""
    from app.models import Participant, Trial

    study_id = _fill_study(url)
    with make_sessionmaker(make_engine(url))() as db:
        for trial in db.query(Trial).all():
            if trial.status == "done":
                trial.final_return = 1.0 + trial.position + trial.participant.number % 3
        pending = db.query(Trial).join(Participant).filter(Participant.number == 2).all()[1]
        pending.final_return, pending.evaluation_pending = None, True
        sloppy = db.query(Trial).join(Participant).filter(Participant.number == 4).first()
        for seq in (8, 9):
            q = Query(trial=sloppy, seq=seq, kind="evaluative", catch=True, expected_answer=1)
            db.add(q)
            db.add(Response(query=q, answer=-1, key="T"))
        db.commit()
    return study_id


def _evaluation_ends(url: str) -> None:
    """Participant 3's final evaluation stores its metrics (as ``evaluate_after_done``)."""
    from app.models import Trial

    with make_sessionmaker(make_engine(url))() as db:
        trial = db.query(Trial).filter(Trial.evaluation_pending.is_(True)).one()
        trial.final_return, trial.evaluation_pending = 2.5, False
        db.commit()


def test_the_report_says_who_is_left_out_and_why(tmp_path: Path) -> None:
    url = pg.url_for(tmp_path)
    upgrade_to_head(url)
    study_id = _left_out_study(url)
    with make_sessionmaker(make_engine(url))() as db:
        data = load_study(db, study_id, min_catch=0.8)
    report = analyse_study(data, extra=["final_return"])
    left = {o.subject: o for o in report.left_out}
    assert [o.subject for o in report.left_out] == ["3", "5", "7"]
    assert left["3"].why == "evaluation pending" and left["3"].measures == ("final_return",)
    assert left["3"].detail == "the final evaluation of trial 2 still running"
    assert left["5"].why == "below catch accuracy" and "catch accuracy 0% below 80%" in (
        left["5"].detail
    )
    assert left["5"].measures == ("T", "NFC", "E", "I", "C", "final_return")
    assert left["7"].why == "incomplete" and left["7"].detail == "phase trial, 1 of 3 trials done"
    assert report.pending_evaluations == 1
    # out of the final policy's metrics only: without them participant 3 is in everything
    plain = analyse_study(data)
    assert [o.subject for o in plain.left_out] == ["5", "7"] and plain.pending_evaluations == 1
    _evaluation_ends(url)
    with make_sessionmaker(make_engine(url))() as db:
        after = analyse_study(load_study(db, study_id, min_catch=0.8), extra=["final_return"])
    assert [o.subject for o in after.left_out] == ["5", "7"] and after.pending_evaluations == 0


def test_the_analysis_page_lists_the_left_out_and_reloads_while_evaluations_run(
    tmp_path: Path,
) -> None:
    from fastapi.testclient import TestClient

    web, url, study_id = _analysis_app(tmp_path, _left_out_study)
    with TestClient(web) as client:
        assert login(client, "ana", "password123", next="/admin").status_code == 200
        page = f"/admin/studies/{study_id}/analysis?extra=final_return&min_catch=0.8"
        html = client.get(page).text
        assert 'id="evaluations-pending">1 final evaluation is still running' in html
        assert '<meta http-equiv="refresh" content="10">' in html
        assert '<tr data-why="evaluation pending"><td>3</td>' in html
        assert '<tr data-why="below catch accuracy"><td>5</td>' in html
        assert (
            '<tr data-why="incomplete"><td>7</td><td>incomplete</td>'
            "<td>phase trial, 1 of 3 trials done</td>" in html
        )
        _evaluation_ends(url)
        html = client.get(page).text
        assert "evaluations-pending" not in html and 'http-equiv="refresh"' not in html
        assert 'data-why="evaluation pending"' not in html and "<td>3</td>" not in html


def test_cli_waits_for_the_final_evaluations(tmp_path: Path) -> None:
    import os
    import subprocess
    import sys

    url = pg.url_for(tmp_path)
    upgrade_to_head(url)
    _left_out_study(url)
    args = ["analyze", "--data-dir", str(tmp_path), "--study", "analysed", "--dv", "final_return"]
    env = {**os.environ, "COLUMNS": "200", "DUALGUIDE_DATABASE_URL": url}
    given_up = CliRunner().invoke(cli, [*args, "--wait", "--wait-timeout", "0.2"], env=env)
    assert given_up.exit_code == 0, given_up.output
    assert "waiting for 1 final evaluation still running" in given_up.output
    assert "1 final evaluation still running after 0.2 s; analysed without them" in (
        given_up.output
    )
    assert "participant 3: evaluation pending (the final evaluation of trial 2 still" in (
        given_up.output
    )
    # waiting: the analysis starts once the evaluation has ended, and leaves nobody out for it
    cli_cmd = [sys.executable, "-c", "from app.cli import main; main()"]
    root = Path(__file__).resolve().parents[2]
    with subprocess.Popen(
        [*cli_cmd, *args, "--wait", "--wait-timeout", "120"],
        cwd=root,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    ) as proc:
        line = proc.stderr.readline()
        assert "waiting for 1 final evaluation still running" in line, line
        _evaluation_ends(url)
        out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert "participant 3:" not in out and "still running" not in out + err
    assert "participant 7: incomplete (phase trial, 1 of 3 trials done)" in out
    plain = CliRunner().invoke(cli, args, env=env)
    assert "still running" not in plain.output

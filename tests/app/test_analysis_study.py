"""The analysis of a study in a real database of the server (SQLite, or PostgreSQL with ``--db``).

The trials' outcomes are written into the database directly (no learner runs here: the
browser test with ``dualguide bot`` participants covers the real flow); the survey goes
through the server's own ``flow.submit_survey``.
"""

from __future__ import annotations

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


def test_analysis_page_and_statistics_csv_need_a_login(tmp_path: Path) -> None:
    from fastapi.testclient import TestClient

    from app.core.config import Settings
    from app.main import create_app
    from app.services.studies import create_experimenter

    web = create_app(
        Settings(data_dir=tmp_path, database_url=pg.url_for(tmp_path)), start_workers=False
    )
    url = web.state.settings.database_url
    study_id = _fill_study(url)
    with make_sessionmaker(make_engine(url))() as db:
        create_experimenter(db, "ana", "password123")
        db.commit()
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

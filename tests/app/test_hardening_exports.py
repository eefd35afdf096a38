"""A formula after leading whitespace is neutralised in exports; a repeated recruiter id is refused.

The app in-process (``TestClient``) on a real database (SQLite, or PostgreSQL with
``--db postgresql``): survey comments stored as a participant's browser would send them,
exported as CSV through the experimenter's route; the public study link given the
recruiter's id twice.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator

import pytest
from experimenter_login import app_with_experimenters, login
from fastapi.testclient import TestClient
from sqlalchemy import select

from app.models import Participant, SurveyAnswer
from app.services.csv_safe import neutralise


@pytest.fixture(scope="module")
def client(tmp_path_factory) -> Iterator[TestClient]:
    """One app for the module, logged in as an experimenter (tests make distinct studies)."""
    web = app_with_experimenters(tmp_path_factory.mktemp("exports") / "data", {"exp": "password1"})
    with TestClient(web) as http:
        login(http, "exp", "password1")
        yield http


def test_neutralise_sees_a_formula_after_leading_whitespace() -> None:
    for formula in ("  =1+1", " +1", "\u00a0-2", "\n@SUM(A1)", " \t=A1"):
        assert neutralise(formula) == "'" + formula
    for text in (" plain", "a = b", "  1+1", "", "=", 3, -1.5, None):
        expected = "'=" if text == "=" else text
        assert neutralise(text) == expected


COMMENTS = ['   =HYPERLINK("http://evil.example/?x="&A1,"click")', " +1", "   fine"]


def test_survey_export_neutralises_formulas_after_spaces(client) -> None:
    res = client.post("/admin/api/studies", json={"name": "csv", "budget": 60, "n_participants": 1})
    study_id = res.json()["id"]
    with client.app.state.sessions() as db:
        participant = db.scalar(select(Participant).where(Participant.study_id == study_id))
        for text in COMMENTS:
            db.add(SurveyAnswer(participant_id=participant.id, question="comment", text=text))
        db.commit()
    res = client.get(f"/admin/studies/{study_id}/export/survey.csv")
    assert res.status_code == 200, res.text
    rows = list(csv.DictReader(io.StringIO(res.text)))
    comments = [r["text"] for r in rows if r["question"] == "comment"]
    assert comments == ["'" + COMMENTS[0], "'" + COMMENTS[1], COMMENTS[2]]


def test_a_repeated_recruiter_id_is_refused(client) -> None:
    res = client.post(
        "/admin/api/studies",
        json={"name": "twice", "slug": "twice", "budget": 60, "n_participants": 2},
    )
    tokens = [link.rsplit("/p/", 1)[1] for link in res.json()["links"]]
    visitor = TestClient(client.app, follow_redirects=False)
    res = visitor.get("/s/twice?PROLIFIC_PID=alice&PROLIFIC_PID=bob")
    assert res.status_code == 422, res.text
    assert "PROLIFIC_PID 2 times" in res.json()["detail"]
    # nothing was assigned: the first id given alone gets the first slot
    res = visitor.get("/s/twice?PROLIFIC_PID=bob")
    assert res.status_code == 303 and res.headers["location"] == f"/p/{tokens[0]}"
    assert visitor.get("/s/twice?PROLIFIC_PID=bob&PROLIFIC_PID=bob").status_code == 422

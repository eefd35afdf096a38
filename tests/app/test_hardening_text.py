"""Text fields refuse control and bidirectional formatting characters with a clear 422.

The app in-process (``TestClient``) on a real database: a SQLite file, or with
``--db postgresql`` a throwaway PostgreSQL (where a NUL would otherwise reach the driver,
which cannot send one: a 500). Each text field a person fills in is tried with a NUL, an
escape, DEL and a right-to-left override; tab and newline pass, and a CR-LF line end is
stored as LF.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from experimenter_login import app_with_experimenters, login
from fastapi.testclient import TestClient

from app.core.errors import Invalid
from app.core.text import check_text
from app.services.studies import create_experimenter

BAD = {"NUL": "\x00", "escape": "\x1b[31m", "DEL": "\x7f", "RTL override": "\u202e"}


@pytest.fixture(scope="module")
def client(tmp_path_factory) -> Iterator[TestClient]:
    """One app for the module, logged in as an experimenter (tests make distinct studies)."""
    web = app_with_experimenters(
        tmp_path_factory.mktemp("text") / "data", {"exp": "password1", "other": "password1"}
    )
    with TestClient(web) as http:
        login(http, "exp", "password1")
        yield http


def _refused(res, field: str) -> str:
    assert res.status_code == 422, res.text
    detail = res.json()["detail"]
    assert field in detail and "character (U+" in detail, detail
    return detail


@pytest.mark.parametrize("what", BAD)
def test_study_fields_refuse_control_characters(client, what) -> None:
    bad = BAD[what]
    base = {"name": "ok", "budget": 60, "n_participants": 1}
    for field, value in (
        ("name", f"study{bad}name"),
        ("instructions", f"read{bad}this"),
        ("completion_code", f"C{bad}1"),
        ("completion_url", f"https://x.example/{bad}"),
    ):
        detail = _refused(client.post("/admin/api/studies", json={**base, field: value}), field)
        assert f"U+{ord(bad[0]):04X}" in detail
    conditions = [
        {"label": f"A{bad}", "algo": "ef-10", "budget": 60},
        {"label": "B", "algo": "dref", "budget": 60},
    ]
    _refused(client.post("/admin/api/studies", json={**base, "conditions": conditions}), "label")
    # nothing was stored
    assert client.get("/admin").text.count("ok</a>") == 0


def test_tab_and_newline_pass_and_crlf_is_stored_as_lf(client) -> None:
    res = client.post(
        "/admin/api/studies",
        json={"name": "tabs\tok", "budget": 60, "instructions": "line 1\r\nline 2\n\tend"},
    )
    assert res.status_code == 200, res.text
    doc = client.get(f"/admin/studies/{res.json()['id']}/export/study.json").json()
    assert doc["name"] == "tabs\tok"
    assert doc["instructions"] == "line 1\nline 2\n\tend"


def test_participant_fields_refuse_control_characters(client) -> None:
    res = client.post("/admin/api/studies", json={"name": "p", "budget": 60, "n_participants": 1})
    token = res.json()["links"][0].rsplit("/p/", 1)[1]
    participant = TestClient(client.app)  # no experimenter cookie
    res = participant.post(f"/p/{token}/api/answer", json={"query_id": 1, "key": "\x00"})
    _refused(res, "key")
    res = participant.post(
        f"/p/{token}/api/survey",
        json={"ratings": [{"trial": 1, "question": "q", "value": 3}], "comment": "hi\x00there"},
    )
    _refused(res, "comment")
    res = participant.post(
        f"/p/{token}/api/survey",
        json={"ratings": [{"trial": 1, "question": "q\u202e", "value": 3}], "comment": ""},
    )
    _refused(res, "question")


def test_usernames_refuse_control_characters(client) -> None:
    res = client.post("/admin/api/studies", json={"name": "c", "budget": 60})
    study = res.json()["id"]
    res = client.post(f"/admin/studies/{study}/collaborators", data={"username": "oth\x00er"})
    _refused(res, "username")
    anonymous = TestClient(client.app)
    page = anonymous.get("/admin/login").text
    token = page.split('name="csrf_token" value="', 1)[1].split('"', 1)[0]
    res = anonymous.post(
        "/admin/login", data={"username": "exp\x00", "password": "password1", "csrf_token": token}
    )
    _refused(res, "username")
    with client.app.state.sessions() as db, pytest.raises(Invalid, match="U\\+202E"):
        create_experimenter(db, "admin\u202e", "password1")


def test_check_text_names_the_character_and_its_place() -> None:
    with pytest.raises(ValueError, match=r"control character \(U\+0007\) at position 3"):
        check_text("ab\x07")
    with pytest.raises(ValueError, match=r"bidirectional formatting character \(U\+2067\)"):
        check_text("\u2067x")
    with pytest.raises(ValueError, match=r"U\+000D"):
        check_text("a\rb")  # a lone CR
    assert check_text("a\tb\r\nc\n") == "a\tb\nc\n"
    assert check_text("Zoë, 名前, émoji 🙂") == "Zoë, 名前, émoji 🙂"


def test_a_nul_in_an_address_is_refused_not_a_server_error(client) -> None:
    res = client.post(
        "/admin/api/studies", json={"name": "links", "budget": 60, "slug": "links-study"}
    )
    assert res.status_code == 200, res.text
    anonymous = TestClient(client.app, follow_redirects=False)
    for path in (
        "/p/ab%00cd",
        "/p/ab%00cd/api/state",
        "/s/links%00study",
        "/s/links-study?PROLIFIC_PID=a%00b",
    ):
        res = anonymous.get(path)
        assert res.status_code in (400, 404, 422), (path, res.status_code, res.text)

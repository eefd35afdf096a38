"""The participant and experimenter API on a real SQLite file: isolation, login, 4xx cases.

In-process app (``create_app``) with its real supervisor and worker processes; the
trials run the TEST-ONLY scripted learners (tests/app/scripted_learners.py), which ask
through the real web teacher: these tests are about the server, not about learning.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from experimenter_login import login
from fastapi.testclient import TestClient

from tests import pg


@pytest.fixture(scope="module")
def server(tmp_path_factory, app_study):  # noqa: ANN001, ANN201
    data = tmp_path_factory.mktemp("api")
    with app_study(data, "api", 3, max_concurrent_learners=4) as (client, tokens, _web):
        yield {"client": client, "tokens": tokens, "db": data / "dualguide.db", "data": data}


def _counts(db: Path) -> tuple[int, int, str]:
    con = pg.connect(db)
    try:
        responses = con.execute("select count(*) from response").fetchone()[0]
        survey = con.execute("select count(*) from survey_answer").fetchone()[0]
        phases = ",".join(r[0] for r in con.execute("select phase from participant order by id"))
        return responses, survey, phases
    finally:
        con.close()


def _pending(client: TestClient, token: str, timeout: float = 60) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        state = client.get(f"/p/{token}/api/state").json()
        if state["query"]:
            return state["query"]
        time.sleep(0.1)
    raise AssertionError("no query came")


def test_isolation_login_and_malformed_input_get_4xx_and_change_nothing(server) -> None:
    client, (a, b, _), db = server["client"], server["tokens"], server["db"]
    assert client.post(f"/p/{a}/api/start").status_code == 200
    assert client.post(f"/p/{b}/api/start").status_code == 200
    qa, qb = _pending(client, a), _pending(client, b)
    clip_a = qa["clips"][0]
    assert client.get(clip_a).headers["content-type"] == "video/mp4"
    before = _counts(db)

    # B cannot see or answer A's query or clip
    assert client.get(clip_a.replace(a, b)).status_code == 404
    assert client.get(f"/p/{b}/clips/{qa['id']}/b.mp4").status_code == 404
    res = client.post(f"/p/{b}/api/answer", json={"query_id": qa["id"], "key": "U"})
    assert res.status_code == 404 and "no query" in res.json()["detail"]
    # no path traversal, no other file names
    for bad in ("../../secret_key", "..%2F..%2Fsecret_key", "a.mp4/../../x"):
        assert client.get(f"/p/{a}/clips/{qa['id']}/{bad}.mp4").status_code in (404, 422)
    assert client.get(f"/p/{a}/clips/{qa['id']}/c.mp4").status_code == 404
    # unknown tokens
    for path in ("/api/state", ""):
        res = client.get(f"/p/not-a-token{path}")
        assert res.status_code == 404
    res = client.post("/p/not-a-token/api/answer", json={"query_id": qa["id"], "key": "U"})
    assert res.status_code == 404 and "unknown participant" in res.json()["detail"]
    # wrong keys and malformed bodies
    for body in (
        {"query_id": qa["id"], "key": "X"},
        {"query_id": qa["id"], "key": "1"},
        {"query_id": qa["id"], "key": ""},
        {"query_id": "abc", "key": "U"},
        {"key": "U"},
    ):
        res = client.post(f"/p/{a}/api/answer", json=body)
        assert res.status_code == 422, body
        assert res.json()["detail"]
    res = client.post(
        f"/p/{a}/api/answer", content=b"{not json", headers={"content-type": "application/json"}
    )
    assert res.status_code == 422
    # wrong phase
    assert client.post(f"/p/{a}/api/start").status_code == 409
    assert client.post(f"/p/{a}/api/next").status_code == 409
    survey = {"ratings": [{"trial": 1, "question": "E", "value": 3}], "comment": ""}
    assert client.post(f"/p/{a}/api/survey", json=survey).status_code == 409
    assert _counts(db) == before

    # answering once works, twice is a 409 that changes nothing
    assert (
        client.post(f"/p/{a}/api/answer", json={"query_id": qa["id"], "key": "u"}).status_code
        == 200
    )
    after_one = _counts(db)
    assert after_one[0] == before[0] + 1
    res = client.post(f"/p/{a}/api/answer", json={"query_id": qa["id"], "key": "T"})
    assert res.status_code == 409 and "already been answered" in res.json()["detail"]
    con = pg.connect(db)
    assert con.execute("select key from response where query_id = ?", (qa["id"],)).fetchone() == (
        "U",
    )
    assert _counts(db) == after_one
    assert qb["id"] != qa["id"]

    # experimenter pages and exports need a login
    for path in ("/admin", "/admin/studies/new", "/admin/studies/1"):
        res = client.get(path, headers={"accept": "text/html"}, follow_redirects=False)
        assert res.status_code == 303 and res.headers["location"].startswith("/admin/login")
    for path in (
        "/admin/api/studies/1/progress",
        "/admin/studies/1/export/survey.csv",
        "/admin/studies/1/export/responses.csv",
        "/admin/studies/1/export/trials.csv",
    ):
        res = client.get(path)
        assert res.status_code == 401 and "log in" in res.json()["detail"]
    assert client.post("/admin/api/participants/1/withdraw").status_code == 401
    assert client.post("/admin/api/studies", json={"name": "x"}).status_code == 401
    res = login(client, "exp", "wrong")
    assert res.status_code == 401
    assert client.get("/admin/api/studies/1/progress").status_code == 401
    assert _counts(db) == after_one


def test_survey_validation_and_withdrawal(server) -> None:
    client, (_, _, c), db = server["client"], server["tokens"], server["db"]
    con = pg.connect(db)
    con.execute("update participant set phase = 'survey' where token = ?", (c,))
    con.commit()
    full = [{"trial": t, "question": q, "value": 4} for t in (1, 2, 3) for q in ("E", "I", "C")]
    before = _counts(db)
    bad_bodies = [
        {"ratings": [dict(r, value=6) if i == 0 else r for i, r in enumerate(full)]},
        {"ratings": [dict(r, value=0) if i == 4 else r for i, r in enumerate(full)]},
        {"ratings": full[:-1]},
        {"ratings": full + [full[0]]},
        {"ratings": [dict(r, trial=9) if i == 0 else r for i, r in enumerate(full)]},
        {"ratings": "many"},
    ]
    for body in bad_bodies:
        res = client.post(f"/p/{c}/api/survey", json=body)
        assert res.status_code == 422, body
        assert res.json()["detail"]
    assert _counts(db) == before
    res = client.post(f"/p/{c}/api/survey", json={"ratings": full, "comment": "fine"})
    assert res.status_code == 200 and res.json()["phase"] == "done"
    assert _counts(db)[1] == before[1] + 10

    # withdrawing stops the participant's robot and closes the link
    login(client, "exp", "password1")
    a = server["tokens"][0]
    pid = pg.connect(db).execute("select id from participant where token = ?", (a,)).fetchone()[0]
    assert client.post(f"/admin/api/participants/{pid}/withdraw").status_code == 200
    assert client.post(f"/admin/api/participants/{pid}/withdraw").status_code == 409
    assert client.post("/admin/api/participants/999/withdraw").status_code == 404
    assert client.get(f"/p/{a}/api/state").json()["phase"] == "withdrawn"
    assert client.post(f"/p/{a}/api/start").status_code == 409
    status = (
        pg.connect(db)
        .execute(
            "select status from trial t join participant p on p.id = t.participant_id where p.token = ? "
            "order by position",
            (a,),
        )
        .fetchall()
    )
    assert [s[0] for s in status] == ["cancelled"] * 3
    assert client.get("/admin/studies/1/export/survey.csv").status_code == 200
    client.cookies.clear()

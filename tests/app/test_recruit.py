"""Online recruitment through the public study link ``/s/<slug>`` (in-process app, real SQLite).

The same recruiter id returns to the same participant slot, a new id gets the next slot
in participant order (so counterbalancing is kept), the cap is enforced, the thanks page
shows the completion code or sends the person on, and every export carries the id.
"""

from __future__ import annotations

import csv
import io
import json
import sqlite3

from experimenter_login import login, new_study

from app.services.counterbalance import order_for

FULL = [{"trial": t, "question": q, "value": 4} for t in (1, 2, 3) for q in ("E", "I", "C")]


def _link(client, path: str) -> str:  # noqa: ANN001
    res = client.get(path, follow_redirects=False)
    assert res.status_code == 303, res.text
    return res.headers["location"]


def test_public_link_assigns_slots_keeps_ids_and_enforces_the_cap(tmp_path, app_study) -> None:  # noqa: ANN001
    with app_study(tmp_path, "Online Pilot", 2, prestart=False) as (client, tokens, web):
        first = _link(client, "/s/online-pilot?PROLIFIC_PID=abc")
        assert first == f"/p/{tokens[0]}"  # the first free slot, in participant order
        assert _link(client, "/s/online-pilot?PROLIFIC_PID=abc") == first
        second = _link(client, "/s/online-pilot?PROLIFIC_PID=xyz")
        assert second == f"/p/{tokens[1]}"
        assert _link(client, "/s/online-pilot?PROLIFIC_PID=abc") == first
        # no cap set: the study's two slots; a third id is turned away, known ids still return
        res = client.get("/s/online-pilot?PROLIFIC_PID=third", follow_redirects=False)
        assert res.status_code == 409 and "full" in res.json()["detail"]
        assert _link(client, "/s/online-pilot?PROLIFIC_PID=xyz") == second
        assert client.get("/s/online-pilot?PROLIFIC_PID=a%20b").status_code == 422
        assert client.get("/s/no-such-study?PROLIFIC_PID=abc").status_code == 404

        # a study with its own id name, a cap beyond its slots, and a completion code
        login(client, "exp", "password1")
        made = new_study(
            client,
            name="mturk",
            slug="mturk-1",
            external_id_param="workerId",
            recruit_cap=3,
            completion_code="C0DE42",
            budget=10,
            n_participants=1,
        )
        assert made["public_link"].endswith("/s/mturk-1?workerId={workerId}")
        client.cookies.clear()
        made = [_link(client, f"/s/mturk-1?workerId=w{i}") for i in range(3)]
        assert len(set(made)) == 3
        assert _link(client, "/s/mturk-1?workerId=w1") == made[1]
        assert client.get("/s/mturk-1?workerId=w3", follow_redirects=False).status_code == 409
        # PROLIFIC_PID is not this study's id name: an anonymous visitor, and it is full
        assert client.get("/s/mturk-1?PROLIFIC_PID=abc", follow_redirects=False).status_code == 409

        db = sqlite3.connect(tmp_path / "dualguide.db")
        rows = db.execute(
            'select p.number, p.external_id, p."order" from participant p join study s '
            "on s.id = p.study_id where s.slug = 'mturk-1' order by p.number"
        ).fetchall()
        # slots added beyond the pre-made one continue the counterbalancing by number
        assert [(n, e) for n, e, _ in rows] == [(0, "w0"), (1, "w1"), (2, "w2")]
        assert [json.loads(o) for _, _, o in rows] == [order_for(n, 3) for n in range(3)]

        # the thanks page shows the code; the survey export carries the id
        token = made[1].rsplit("/", 1)[1]
        db.execute("update participant set phase = 'survey' where token = ?", (token,))
        db.commit()
        res = client.post(f"/p/{token}/api/survey", json={"ratings": FULL, "comment": "ok"})
        assert res.status_code == 200 and res.json()["phase"] == "done"
        page = client.get(f"/p/{token}").text
        assert 'id="completion-code"' in page and "C0DE42" in page
        login(client, "exp", "password1")
        study_id = db.execute("select id from study where slug = 'mturk-1'").fetchone()[0]
        for what in ("survey", "responses", "trials"):
            text = client.get(f"/admin/studies/{study_id}/export/{what}.csv").text
            rows = list(csv.DictReader(io.StringIO(text)))
            assert "external_id" in text.splitlines()[0]
            if what == "survey":
                assert {r["external_id"] for r in rows} == {"w1"} and len(rows) == 10
            if what == "trials":
                assert sorted({r["external_id"] for r in rows}) == ["w0", "w1", "w2"]
        # study.json: the configuration to run the study again (the study-file schema)
        res = client.get(f"/admin/studies/{study_id}/export/study.json")
        assert res.status_code == 200 and "attachment" in res.headers["content-disposition"]
        document = res.json()
        assert document["slug"] == "mturk-1" and document["external_id_param"] == "workerId"
        assert document["recruit_cap"] == 3 and document["completion_code"] == "C0DE42"
        assert document["code_version"].startswith("0.1.0+g")
        assert [c["budget"] for c in document["conditions"]] == [10, 10, 10]
        again = dict(document, name="mturk again", slug="mturk-2")
        res = client.post("/admin/api/studies", json=again)
        assert res.status_code == 200, res.text
        copy = client.get(f"/admin/studies/{res.json()['id']}/export/study.json").json()
        assert {k: v for k, v in copy.items() if k not in ("name", "slug")} == {
            k: v for k, v in document.items() if k not in ("name", "slug")
        }
        dashboard = client.get(f"/admin/studies/{study_id}").text
        assert (
            "/s/mturk-1?workerId={workerId}" in dashboard
            and "3 of\n        3 assigned" in dashboard
        )


def test_thanks_page_redirects_to_the_completion_address(tmp_path, app_study) -> None:  # noqa: ANN001
    with app_study(tmp_path, "first", 1, prestart=False) as (client, _tokens, _web):
        login(client, "exp", "password1")
        url = "https://app.prolific.com/submissions/complete?cc=ABC123"
        res = client.post(
            "/admin/api/studies",
            json={"name": "redir", "completion_url": url, "budget": 10, "n_participants": 1},
        )
        assert res.status_code == 200
        bad = client.post(
            "/admin/api/studies",
            json={"name": "bad", "completion_url": "javascript:alert(1)", "n_participants": 1},
        )
        assert bad.status_code == 422
        client.cookies.clear()
        token = _link(client, "/s/redir?PROLIFIC_PID=p1").rsplit("/", 1)[1]
        db = sqlite3.connect(tmp_path / "dualguide.db")
        db.execute("update participant set phase = 'survey' where token = ?", (token,))
        db.commit()
        assert client.post(f"/p/{token}/api/survey", json={"ratings": FULL}).status_code == 200
        page = client.get(f"/p/{token}").text
        assert f'<meta http-equiv="refresh" content="3;url={url}">' in page
        assert 'id="completion-link"' in page

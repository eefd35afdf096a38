"""The public study link: a recruiter id is not a password, and slots are not hoarded.

In-process app (its real supervisor, the scripted learners) on the session's database:

- a returning recruiter id reaches its slot only from the browser that got it (the
  ``dualguide_recruit`` cookie, HttpOnly, SameSite=Lax, Secure when configured); from
  another browser a 403 page that carries no participant link, also once the study is
  full; a study that trusts its ids (``trust_external_ids``, in the API, study files and
  study.json) lets the id back in from any browser;
- a slot handed out and never started is given back after ``recruit_hold_s`` under a
  new link token (the old link no longer opens); a started one is kept;
- a slot whose participant link was opened directly is never handed out.
"""

from __future__ import annotations

import json
from datetime import timedelta

from experimenter_login import add_experimenter, login

from app.models import Participant, utcnow

HTML = {"accept": "text/html,application/xhtml+xml"}


def _visit(client, path: str, **headers: str):  # noqa: ANN001, ANN202 (httpx)
    return client.get(path, follow_redirects=False, headers=headers)


def _token(res) -> str:  # noqa: ANN001
    assert res.status_code == 303, res.text
    return res.headers["location"].rsplit("/p/", 1)[1]


def test_a_returning_id_reaches_its_slot_only_from_its_browser(tmp_path, app_study) -> None:  # noqa: ANN001
    with app_study(tmp_path, "Id Check", 2, prestart=False) as (client, tokens, web):
        first = _visit(client, "/s/id-check?PROLIFIC_PID=alice")
        assert _token(first) == tokens[0]
        cookie = first.headers["set-cookie"]
        assert cookie.startswith("dualguide_recruit=")
        flags = {part.strip().lower() for part in cookie.split(";")[1:]}
        assert {"httponly", "samesite=lax", "path=/s/"} <= flags
        assert "secure" not in flags  # plain http on loopback
        assert _token(_visit(client, "/s/id-check?PROLIFIC_PID=alice")) == tokens[0]
        assert _token(_visit(client, "/s/id-check?PROLIFIC_PID=bob")) == tokens[1]
        mine = dict(client.cookies)

        # another browser knows alice's id: refused, and told nothing of her link
        client.cookies.clear()
        for headers in ({}, HTML):
            res = _visit(client, "/s/id-check?PROLIFIC_PID=alice", **headers)
            assert res.status_code == 403, res.text
            assert "another browser" in res.text
            assert tokens[0] not in res.text and "/p/" not in res.text
            assert "location" not in res.headers
        assert "<html" in _visit(client, "/s/id-check?PROLIFIC_PID=alice", **HTML).text.lower()
        # the study is full now: still refused for alice's id, a new id is turned away
        assert _visit(client, "/s/id-check?PROLIFIC_PID=alice").status_code == 403
        assert _visit(client, "/s/id-check?PROLIFIC_PID=carol").status_code == 409
        # a forged cookie is not alice's browser either
        client.cookies.set("dualguide_recruit", "x" * 43, path="/s/")
        assert _visit(client, "/s/id-check?PROLIFIC_PID=alice").status_code == 403
        # her own browser still gets back in, full or not
        client.cookies.clear()
        for name, value in mine.items():
            client.cookies.set(name, value, path="/s/")
        assert _token(_visit(client, "/s/id-check?PROLIFIC_PID=alice")) == tokens[0]

        # Secure when configured
        web.state.settings = web.state.settings.model_copy(update={"cookie_secure": True})
        res = _visit(client, "/s/id-check?PROLIFIC_PID=alice")
        assert "secure" in {p.strip().lower() for p in res.headers["set-cookie"].split(";")}


def test_a_study_that_trusts_its_ids_lets_them_in_from_any_browser(tmp_path, app_study) -> None:  # noqa: ANN001
    with app_study(tmp_path, "plain", 1, prestart=False) as (client, _tokens, _web):
        login(client, "exp", "password1")
        made = {}
        for name, trusted in (("trusted", True), ("default", None)):
            spec = {"name": name, "n_participants": 1, "budget": 10}
            if trusted is not None:
                spec["trust_external_ids"] = trusted
            res = client.post("/admin/api/studies", json=spec)
            assert res.status_code == 200, res.text
            made[name] = res.json()["id"]
        for name, trusted in (("trusted", True), ("default", False)):
            document = client.get(f"/admin/studies/{made[name]}/export/study.json").json()
            assert document["trust_external_ids"] is trusted
        client.cookies.clear()
        slot = _token(_visit(client, "/s/trusted?PROLIFIC_PID=dana"))
        client.cookies.clear()
        assert _token(_visit(client, "/s/trusted?PROLIFIC_PID=dana")) == slot
        _token(_visit(client, "/s/default?PROLIFIC_PID=dana"))
        client.cookies.clear()
        assert _visit(client, "/s/default?PROLIFIC_PID=dana").status_code == 403


def test_study_file_sets_trusted_ids(tmp_path, run_cli) -> None:  # noqa: ANN001
    data = tmp_path / "data"
    path = tmp_path / "study.json"
    path.write_text(
        json.dumps({"name": "from file", "n_participants": 1, "trust_external_ids": True})
    )
    add_experimenter(data, "lab", "password1")
    made = run_cli(
        "study", "create", "--file", str(path), "--data-dir", str(data), "--owner", "lab"
    )  # fmt: skip
    assert made.returncode == 0, made.stderr
    shown = run_cli("study", "show", "--study", "from file", "--data-dir", str(data))
    assert shown.returncode == 0, shown.stderr
    assert json.loads(shown.stdout)["trust_external_ids"] is True


def test_unstarted_slots_are_given_back_started_and_opened_ones_kept(tmp_path, app_study) -> None:  # noqa: ANN001
    with app_study(tmp_path, "Hold", 4, prestart=False) as (client, tokens, web):
        # an experimenter sent slot 0's link directly, and it was opened
        assert client.get(f"/p/{tokens[0]}").status_code == 200
        idle = _token(_visit(client, "/s/hold?PROLIFIC_PID=idle"))
        assert idle == tokens[1]  # never the opened slot 0
        client.cookies.clear()
        busy = _token(_visit(client, "/s/hold?PROLIFIC_PID=busy"))
        assert busy == tokens[2]
        assert client.get(f"/p/{busy}").status_code == 200
        assert client.post(f"/p/{busy}/api/start").status_code == 200

        # both were handed out longer ago than recruit_hold_s
        hold = web.state.settings.recruit_hold_s
        assert hold == 1800.0  # the default: half an hour
        with web.state.sessions() as db:
            for slot in db.query(Participant).filter(Participant.token.in_([idle, busy])):
                slot.recruited_at = utcnow() - timedelta(seconds=hold + 60)
            db.commit()
        client.cookies.clear()
        again = _token(_visit(client, "/s/hold?PROLIFIC_PID=newcomer"))
        with web.state.sessions() as db:
            numbers = {p.token: p.number for p in db.query(Participant)}
            ids = {p.number: p.external_id for p in db.query(Participant)}
        assert numbers[again] == 1 and again != idle  # slot 1, under a new link token
        assert ids == {0: None, 1: "newcomer", 2: "busy", 3: None}
        assert client.get(f"/p/{idle}/api/state").status_code == 404  # the old link is dead
        assert client.get(f"/p/{busy}/api/state").json()["phase"] != "instructions"
        # the idle id, back later from its own browser, is a newcomer now: the next free slot
        client.cookies.clear()
        assert _token(_visit(client, "/s/hold?PROLIFIC_PID=idle")) == tokens[3]

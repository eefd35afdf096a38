"""Catch queries cannot be told from the learner's own by anything the page receives.

In-process app with its real supervisor and worker processes running the TEST-ONLY
scripted learners (their catch material: a dot moving one way or the other, a pair of
segments), a study of each guidance type with half its queries preceded by a catch
query. A participant answers every query; at each new query the page state (the poll's
and the ORM path's, which must agree) is kept with whether the database marks it catch.
Then: the same keys with the same value types; an evaluative catch query carries an
abstract state like the learner's (the same predicates, 0/1); its clip addresses, the
"latest clip", the ids and the query numbers follow the same pattern; the clips are
served with the same headers; the progress shown at an evaluative catch query lies
between that of the queries around it, as a learner's query would.
"""

from __future__ import annotations

import json
import re
import time
from typing import Any

import pytest
from experimenter_login import link_tokens, login, new_study

from app.models import Participant
from app.services import flow
from tests import pg

KEYS = {"evaluative": "T", "preference": "2"}


def shape(value: Any) -> Any:
    """The keys and value types of a JSON value (a list: the shapes of its items)."""
    if isinstance(value, dict):
        return {k: shape(v) for k, v in value.items()}
    if isinstance(value, list):
        return ["list", sorted({json.dumps(shape(v), sort_keys=True) for v in value})]
    return type(value).__name__


def _walk(client, web, token: str, guidance: str, timeout: float = 240) -> list[dict]:  # noqa: ANN001
    """Every query the participant is asked, in order: its page state and catch flag."""
    db = pg.connect(web.state.settings.data_dir)
    seen: list[dict] = []
    assert client.post(f"/p/{token}/api/start").status_code == 200
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            state = client.get(f"/p/{token}/api/state").json()
            if state["phase"] == "trial_done":
                assert client.post(f"/p/{token}/api/next").status_code == 200
            elif state["phase"] == "survey":
                return seen
            elif state["query"]:
                state = _settled(client, web, token, state)
                query = state["query"]
                catch = db.execute("select catch from query where id = ?", (query["id"],))
                seen.append({"state": state, "catch": bool(catch.fetchone()[0])})
                res = client.post(
                    f"/p/{token}/api/answer", json={"query_id": query["id"], "key": KEYS[guidance]}
                )
                assert res.status_code == 200, res.text
                continue
            time.sleep(0.02)
    finally:
        db.close()
    raise AssertionError(f"the participant did not reach the survey; asked {len(seen)}")


def _settled(client, web, token: str, state: dict) -> dict:  # noqa: ANN001
    """The poll's state once the ORM path builds the same (the poll reads the trial row and
    its queries in two statements: a query stored in between shows the row before it)."""
    for _ in range(20):
        with web.state.sessions() as session:
            participant = session.query(Participant).filter_by(token=token).one()
            built = flow.participant_state(session, participant)
            session.rollback()  # (it marks the query shown; the poll did already)
        if built == state:
            return state
        state = client.get(f"/p/{token}/api/state").json()
    raise AssertionError(f"the poll and the ORM path disagree:\n{state}\n{built}")


@pytest.mark.parametrize(("guidance", "budget"), [("evaluative", 40), ("preference", 6)])
def test_catch_queries_look_like_the_learners_own(tmp_path, app_study, guidance, budget) -> None:  # noqa: ANN001
    with app_study(tmp_path, "first", 0) as (client, _, web):
        login(client, "exp", "password1")
        made = new_study(
            client, name="catch", guidance=guidance, budget=budget, n_participants=1, catch_rate=0.5
        )
        (token,) = link_tokens(made["links"])
        client.cookies.clear()
        asked = _walk(client, web, token, guidance)
        catch = [a["state"] for a in asked if a["catch"]]
        real = [a["state"] for a in asked if not a["catch"]]
        assert catch and len(real) == 3 * (budget // 5 if guidance == "evaluative" else budget)

        # the same keys and value types, in the whole state
        shapes = {json.dumps(shape(s), sort_keys=True) for s in catch}
        assert shapes == {json.dumps(shape(s), sort_keys=True) for s in real}
        assert len(shapes) == 1, shapes
        if guidance == "evaluative":  # an abstract state like the learner's: 3 predicates
            for state in catch + real:
                g = state["query"]["abstract_state"]
                assert len(g) == 3 and set(g) <= {0, 1}, g
        else:  # the learner's comparisons carry none; neither do the catch pairs
            assert {s["query"]["abstract_state"] is None for s in catch + real} == {True}
            assert {len(s["query"]["features"]) for s in catch + real} == {2}
        assert {s["query"]["hint"] for s in catch + real} == {None}

        # addresses and ids: one pattern; the "latest clip" is the query's own clip
        clip = re.compile(rf"/p/{re.escape(token)}/clips/(\d+)/([ab])\.mp4")
        for state in catch + real:
            query = state["query"]
            found = [clip.fullmatch(url) for url in query["clips"]]
            assert all(found) and {int(m.group(1)) for m in found} == {query["id"]}
            assert [m.group(2) for m in found] == list("ab"[: len(found)])
            assert state["trial"]["latest_clip"] == query["clips"][0]
            assert state["trial"]["waiting_on"] == "person"
        for number in {s["trial"]["number"] for s in catch + real}:
            queries = [
                a["state"]["query"] for a in asked if a["state"]["trial"]["number"] == number
            ]
            assert [q["seq"] for q in queries] == list(range(len(queries)))
            assert [q["id"] for q in queries] == sorted(q["id"] for q in queries)
            assert [q["kind"] for q in queries] == [guidance] * len(queries)

        # the clips are served alike (the same headers, the same content type)
        served = [client.get(s["query"]["clips"][0]) for s in (catch[0], real[0])]
        assert [r.status_code for r in served] == [200, 200]
        assert served[0].headers.keys() == served[1].headers.keys()
        assert {r.headers["content-type"] for r in served} == {"video/mp4"}

        if guidance == "evaluative":  # progress at a catch query: between its neighbours'
            between = []
            for i, item in enumerate(asked[1:-1], start=1):
                before, here, after = (asked[j]["state"]["trial"] for j in (i - 1, i, i + 1))
                if item["catch"] and before["number"] == here["number"] == after["number"]:
                    assert before["steps_done"] <= here["steps_done"] <= after["steps_done"]
                    between.append(before["steps_done"] < here["steps_done"] < after["steps_done"])
            # (strictly, unless the progress shown had reached the learner's step already)
            assert between and sum(between) >= len(between) / 2, between

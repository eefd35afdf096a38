"""Catch queries: known-answer queries mixed into trials, scored, never given to the learner.

In-process app with its real supervisor and worker processes running the TEST-ONLY
scripted learners (tests/app/scripted_learners.py), whose catch material is a dot moving
one way or the other. Four participants answer every learner query "bad" (T); three
answer the catch queries as expected, one (participant 2) answers them wrongly. The scripted
evaluative learner's final return counts the "good" answers it received, so it stays 0
only if no catch answer (some of which are "good") reached it.
"""

from __future__ import annotations

import csv
import io
import json
import sqlite3
import time

from experimenter_login import link_tokens, login, new_study


def _survey(i: int) -> list[dict]:
    """Ratings that differ between participants (an ANOVA needs some spread)."""
    return [
        {"trial": t, "question": q, "value": 1 + (i * 3 + t * 2 + k) % 5}
        for t in (1, 2, 3)
        for k, q in enumerate(("E", "I", "C"))
    ]


WRONG = {1: "T", -1: "U"}
RIGHT = {1: "U", -1: "T"}


def _drive(client, tokens, db, answer_catch, other="T", timeout: float = 240) -> None:  # noqa: ANN001
    """Every participant through their three trials and the survey."""
    for token in tokens:
        assert client.post(f"/p/{token}/api/start").status_code == 200
    left = set(tokens)
    deadline = time.monotonic() + timeout
    while left and time.monotonic() < deadline:
        for token in sorted(left):
            state = client.get(f"/p/{token}/api/state").json()
            if state["phase"] == "trial_done":
                assert client.post(f"/p/{token}/api/next").status_code == 200
            elif state["phase"] == "survey":
                ratings = _survey(tokens.index(token))
                res = client.post(f"/p/{token}/api/survey", json={"ratings": ratings})
                assert res.status_code == 200
                left.discard(token)
            elif state["query"]:
                qid = state["query"]["id"]
                catch, expected = db.execute(
                    "select catch, expected_answer from query where id = ?", (qid,)
                ).fetchone()
                key = answer_catch[token][expected] if catch else other
                res = client.post(f"/p/{token}/api/answer", json={"query_id": qid, "key": key})
                assert res.status_code == 200, res.text
        time.sleep(0.05)
    assert not left, f"participants not finished: {left}"


def test_catch_queries_are_scored_exported_and_kept_from_the_learner(tmp_path, app_study) -> None:  # noqa: ANN001
    with app_study(tmp_path, "first", 0, max_concurrent_learners=4) as (client, _, _web):
        login(client, "exp", "password1")
        made = new_study(client, name="catch", budget=40, n_participants=4, catch_rate=0.5)
        study_id, tokens = made["id"], link_tokens(made["links"])
        client.cookies.clear()
        db = sqlite3.connect(tmp_path / "dualguide.db", isolation_level=None)
        answers = {t: WRONG if i == 1 else RIGHT for i, t in enumerate(tokens)}
        _drive(client, tokens, db, answers)

        login(client, "exp", "password1")
        export = client.get(f"/admin/studies/{study_id}/export/responses.csv").text
        rows = list(csv.DictReader(io.StringIO(export)))
        caught = [r for r in rows if r["catch"] == "1"]
        assert caught, "no catch query was asked"
        assert {r["expected_answer"] for r in caught} == {"1", "-1"}
        by_participant = {}
        for r in caught:
            by_participant.setdefault(r["participant"], []).append(int(r["correct"]))
        assert by_participant["1"] and set(by_participant["1"]) == {1}
        assert by_participant["2"] and set(by_participant["2"]) == {0}
        assert {r["catch_accuracy"] for r in rows if r["participant"] == "2"} == {"0.0"}
        assert {r["catch_accuracy"] for r in rows if r["participant"] == "1"} == {"1.0"}
        for r in rows:  # provenance on every row
            assert r["code_version"].startswith("0.1.0+g") and len(r["clip_sha256"]) == 64
            assert r["checkpoint_sha256"] == "" or len(r["checkpoint_sha256"]) == 64
            assert r["learner_seed"] != ""
        assert all(r["clip_sha256_b"] == "" for r in rows)
        # a catch query's clip is the scripted dot, so trials share clip hashes
        trials = list(
            csv.DictReader(
                io.StringIO(client.get(f"/admin/studies/{study_id}/export/trials.csv").text)
            )
        )
        assert len(trials) == 12
        for t in trials:
            assert t["status"] == "done"
            assert t["queries"] == "8"  # the learner's own (40 steps, one every 5)
            assert t["final_return"] == "0.0"  # it never got a "good" answer
            assert int(t["catch_queries"]) == sum(
                1
                for r in caught
                if r["participant"] == t["participant"] and r["trial"] == t["trial"]
            )
        good_catches = [r for r in caught if r["participant"] == "1" and r["key"] == "U"]
        assert good_catches, "participant 1 gave no catch query a 'good' answer"

        # the analysis page leaves participant 2 out on request, with the reason
        page = client.get(f"/admin/studies/{study_id}/analysis?min_catch=0.5")
        assert page.status_code == 200, page.text[:500]
        assert 'id="catch-excluded"' in page.text and "participant 2." in page.text
        assert "catch accuracy 0% below 50%" in page.text
        full = client.get(f"/admin/studies/{study_id}/analysis")
        assert 'id="catch-excluded"' not in full.text
        dashboard = client.get(f"/admin/api/studies/{study_id}/progress").json()
        accuracy = [p["catch"]["accuracy"] for p in dashboard["participants"]]
        assert accuracy == [1.0, 0.0, 1.0, 1.0]


def test_preference_catch_pairs_have_a_clear_winner(tmp_path, app_study) -> None:  # noqa: ANN001
    with app_study(tmp_path, "first", 0) as (client, _, _web):
        login(client, "exp", "password1")
        made = new_study(
            client, name="pcatch", guidance="preference", budget=6, n_participants=1, catch_rate=0.5
        )
        (token,) = link_tokens(made["links"])
        client.cookies.clear()
        db = sqlite3.connect(tmp_path / "dualguide.db", isolation_level=None)
        _drive(client, [token], db, {token: {0: "1", 1: "2"}}, other="2")
        rows = db.execute(
            "select q.seq, q.catch, q.expected_answer, q.info, q.clip_sha256, q.clip_sha256_b,"
            " r.answer from query q join response r on r.query_id = q.id order by q.trial_id, q.seq"
        ).fetchall()
    caught = [r for r in rows if r[1]]
    assert caught and len(rows) - len(caught) == 18  # 6 learner queries in each of 3 trials
    for _seq, _c, expected, info, sha_a, sha_b, answer in caught:
        features = json.loads(info)
        better = 0 if features["features_a"][0] > features["features_b"][0] else 1
        assert expected == better == answer
        assert len(sha_a) == 64 and len(sha_b) == 64 and sha_a != sha_b
    assert {r[2] for r in caught} == {0, 1}  # the winner is shown first or second

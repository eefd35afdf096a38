"""A third guidance type from outside the product runs end to end in Chromium.

The 1-5 rating type lives only under ``tests/plugins/rating`` (its type object, partial
and learner); the server learns it from ``DUALGUIDE_GUIDANCE_PLUGINS``. A real server
(``dualguide serve`` subprocess, SQLite file, worker processes with the real learner
factory, which asks the type to build the trial: a rollout in Reaching-Sim whose clips the
real renderer draws), a real headless Chromium. The study is made through the API; the
participant watches the clips, presses the rating keys, fills the survey, and the exports
hold exactly the keys pressed, their ratings and each trial's mean rating.
"""

from __future__ import annotations

from statistics import mean

import httpx
from experimenter_login import add_experimenter, login
from playwright.sync_api import expect

from tests.e2e.test_e2e_participant import _answer_trials, _exports, _fill_survey
from tests.plugins import rating

PASSWORD = "e2e-password"
PLUGIN = "tests.plugins.rating"
QUERIES = 3


def _create_study(url: str) -> tuple[int, str]:
    """A one-participant rating study made through the API: its id and participant token."""
    with httpx.Client(base_url=url) as http:
        login(http, "exp", PASSWORD)
        form = http.get("/admin/studies/new")
        assert form.status_code == 200 and rating.Rating.title in form.text
        res = http.post(
            "/admin/api/studies",
            json={
                "name": "e2e rating",
                "task": "reaching-sim",
                "guidance": rating.NAME,
                "budget": QUERIES,
                "n_participants": 1,
            },
        )
        assert res.status_code in (200, 201), res.text
        body = res.json()
        return int(body["id"]), body["links"][0].rsplit("/p/", 1)[1]


def test_rating_type_from_a_plugin_runs_end_to_end(tmp_path, live_server, browser) -> None:
    data = tmp_path / "data"
    add_experimenter(data, "exp", PASSWORD)
    server = live_server(
        data, learner_factory=None, max_concurrent_learners=1, guidance_plugins=PLUGIN
    )
    study_id, token = _create_study(server.url)
    n_trials = len(rating.Rating.conditions)
    page = browser.new_page()
    page.goto(f"{server.url}/p/{token}")
    expect(page.locator("#instructions")).to_contain_text("from 1 (very bad) to 5")
    assert page.locator(".legend-item").count() == len(rating.RATINGS)
    page.click("#start")
    expect(page.locator(".answer")).to_have_count(len(rating.RATINGS))
    keys = [str(n) for n in rating.RATINGS]
    pressed = _answer_trials(page, keys, n_trials, check_clip="#clip-a")
    assert len(pressed) == n_trials * QUERIES
    given = _fill_survey(page, n_trials)

    rows = _exports(server.url, study_id)
    answered = [r for r in rows["responses"] if r["key"]]
    assert {int(r["query_id"]): r["key"] for r in answered} == dict(pressed)
    assert all(r["kind"] == rating.NAME and r["answer"] == r["key"] for r in answered)
    survey = {
        (int(r["trial"]), r["question"]): int(r["value"])
        for r in rows["survey"]
        if r["question"] != "comment"
    }
    assert survey == given
    trials = rows["trials"]
    assert [r["status"] for r in trials] == ["done"] * n_trials
    for row in trials:  # the learner got the ratings pressed: their mean is its result
        ratings = [int(r["answer"]) for r in answered if r["trial"] == row["trial"]]
        assert len(ratings) == QUERIES
        assert float(row["final_return"]) == mean(ratings)
    page.close()

"""A participant completes a study in Chromium with the keys, survey included (real learners).

A real server (``dualguide serve`` subprocess, SQLite file, worker processes running the
real ``learners.evaluative`` / ``learners.preference`` learners on Reaching-Sim with tiny
budgets), a real headless Chromium. The test presses the keys of the legend, checks that
the query clip really plays (readyState, currentTime advancing), fills the survey by
clicking, and then checks the exports hold exactly the keys pressed and the ratings given.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import httpx
from experimenter_login import login
from playwright.sync_api import Page, expect

from app.core.config import Settings
from app.db import make_engine, make_sessionmaker, upgrade_to_head
from app.services.studies import StudySpec, create_experimenter, create_study
from tests import pg
from tests.docs_screenshots import docs_screenshot

PASSWORD = "e2e-password"


def _make_study(data_dir: Path, guidance: str, budget: int) -> list[str]:
    """A one-participant study created in the data folder's database; its token."""
    settings = Settings(data_dir=data_dir, database_url=pg.url_for(data_dir)).resolved()
    upgrade_to_head(settings.database_url)
    sessions = make_sessionmaker(make_engine(settings.database_url))
    with sessions() as db:
        create_experimenter(db, "exp", PASSWORD)
        spec = StudySpec(
            name=f"e2e {guidance}",
            task="reaching-sim",
            guidance=guidance,
            budget=budget,
            n_participants=1,
        )
        study = create_study(db, spec)
        db.commit()
        return [p.token for p in study.participants]


def _clip_plays(page: Page, selector: str) -> None:
    """The video element has data and its currentTime advances (it really plays)."""
    page.wait_for_function(
        f"() => {{ const v = document.querySelector('{selector}'); return v && v.readyState >= 2; }}",
        timeout=30_000,
    )
    page.evaluate(
        f"""() => {{ const v = document.querySelector('{selector}'); window.__ticks = 0;
        v.addEventListener('timeupdate', () => {{ window.__ticks += 1; }}); v.play(); }}"""
    )
    page.wait_for_function("() => window.__ticks >= 2", timeout=20_000)
    state = page.evaluate(
        f"() => {{ const v = document.querySelector('{selector}'); "
        "return {ready: v.readyState, error: v.error, w: v.videoWidth, dur: v.duration}; }"
    )
    assert state["ready"] >= 2 and state["error"] is None and state["w"] > 0 and state["dur"] > 0


def _answer_trials(
    page: Page, keys: list[str], n_trials: int, check_clip: str | None, shot: str = ""
) -> list[tuple[int, str]]:
    """Press keys (cycling through ``keys``) for every query of every trial; returns (query, key).

    ``shot``: the name of the docs' screenshot of the first query, its clip playing.
    """
    pressed: list[tuple[int, str]] = []
    for trial in range(1, n_trials + 1):
        expect(page.locator("#trial-number")).to_have_text(str(trial), timeout=60_000)
        last = ""
        while True:
            page.wait_for_function(
                """(last) => { const s = document.getElementById('stage');
                return document.getElementById('trial-done') || (s && s.dataset.query && s.dataset.query !== last
                  && !document.querySelector('.answer').disabled); }""",
                arg=last,
                timeout=180_000,
                polling=100,
            )
            if page.locator("#trial-done").count():
                break
            query = page.locator("#stage").get_attribute("data-query")
            if check_clip and not pressed:
                _clip_plays(page, check_clip)
                if shot:
                    docs_screenshot(page, shot)
            key = keys[len(pressed) % len(keys)]
            page.keyboard.press(key)
            pressed.append((int(query), key.upper()))
            last = query
        if page.locator("#reward").count():
            assert page.locator("#reward tr").count() > 0  # the learned reward with its features
            assert page.locator("#reward .feature").first.inner_text().strip()
        page.click("#next")
        if trial < n_trials:
            expect(page.locator("#trial")).to_be_visible(timeout=30_000)
    return pressed


def _fill_survey(page: Page, n_trials: int) -> dict[tuple[int, str], int]:
    expect(page.locator("#survey")).to_be_visible(timeout=30_000)
    given = {}
    for t in range(1, n_trials + 1):
        for i, code in enumerate(("E", "I", "C")):
            value = (t + i) % 5 + 1
            page.locator(f"input[name='{code}_{t}'][value='{value}'] + span").click()
            given[(t, code)] = value
    page.fill("#comment", "clear clips, thanks")
    page.click("#submit-survey")
    expect(page.locator("#thanks")).to_be_visible(timeout=30_000)
    return given


def _exports(server_url: str, study_id: int) -> dict[str, list[dict[str, str]]]:
    with httpx.Client(base_url=server_url) as http:
        login(http, "exp", PASSWORD)
        out = {}
        for what in ("responses", "survey", "trials"):
            res = http.get(f"/admin/studies/{study_id}/export/{what}.csv")
            assert res.status_code == 200
            out[what] = list(csv.DictReader(io.StringIO(res.text)))
        return out


def _check_exports(server, pressed, given, guidance) -> None:  # noqa: ANN001
    rows = _exports(server.url, 1)
    answered = {int(r["query_id"]): r["key"] for r in rows["responses"] if r["key"]}
    assert answered == dict(pressed)
    survey = {
        (int(r["trial"]), r["question"]): int(r["value"])
        for r in rows["survey"]
        if r["question"] != "comment"
    }
    assert survey == given
    assert [r["text"] for r in rows["survey"] if r["question"] == "comment"] == [
        "clear clips, thanks"
    ]
    trials = rows["trials"]
    assert [r["status"] for r in trials] == ["done"] * 3
    if guidance == "preference":
        assert all(r["theta"].startswith("[") and r["feature_names"] for r in trials)
    else:
        nfc = sum(int(r["NFC"]) for r in trials)
        assert nfc == sum(1 for _, k in pressed if k == "Y")


def test_participant_completes_evaluative_study_with_keys(tmp_path, live_server, browser) -> None:
    data = tmp_path / "data"
    token = _make_study(data, "evaluative", budget=6)[0]
    server = live_server(data, learner_factory=None, eval_episodes=0, max_concurrent_learners=1)
    page = browser.new_page()
    page.goto(f"{server.url}/p/{token}")
    expect(page.locator("#instructions")).to_contain_text("pressing the U key")
    page.click("#start")
    pressed = _answer_trials(
        page, ["u", "t", "y"], 3, check_clip="#clip-a", shot="trial-evaluative-1280x720"
    )
    given = _fill_survey(page, 3)
    page.reload()
    expect(page.locator("#thanks")).to_be_visible()  # the server keeps the participant there
    _check_exports(server, pressed, given, "evaluative")
    # every answer is a real clip file in the data folder
    con = pg.connect(data / "dualguide.db")
    clips = [r[0] for r in con.execute("select clip_path from query")]
    assert clips and all((data / "clips" / c).stat().st_size > 500 for c in clips)
    page.close()


def test_participant_completes_preference_study_with_keys(tmp_path, live_server, browser) -> None:
    data = tmp_path / "data"
    token = _make_study(data, "preference", budget=2)[0]
    server = live_server(
        data,
        learner_factory=None,
        preference_pool_size=4,
        max_concurrent_learners=1,
        cache=tmp_path / "cache",  # DUALGUIDE_CACHE: the learners' pool cache, kept per test
    )
    page = browser.new_page()
    page.goto(f"{server.url}/p/{token}")
    expect(page.locator("#instructions")).to_contain_text("press the 1 key")
    page.click("#start")
    pressed = _answer_trials(
        page, ["1", "2"], 3, check_clip="#clip-b", shot="trial-preference-1280x720"
    )
    expect(page.locator("#reward-recap .recap")).to_have_count(3)  # shown for question 2
    given = _fill_survey(page, 3)
    _check_exports(server, pressed, given, "preference")
    page.close()

"""The experimenter in Chromium: log in, create a study, watch live progress, withdraw, export.

Real server subprocess with the real learners (Reaching-Sim, 3 steps per trial), a real
Chromium for the experimenter, and a scripted participant (the same HTTP calls as the
participant's page) on the study's first link. The downloaded CSVs must hold exactly what
the participant entered.
"""

from __future__ import annotations

import csv
import io
import time

import httpx
from playwright.sync_api import expect

from app.bot import choose_key  # noqa: F401  (the bot module the CLI uses is importable)
from tests.docs_screenshots import docs_screenshot


def _wait_query(http: httpx.Client, token: str, last: int | None) -> dict:
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline:
        state = http.get(f"/p/{token}/api/state").json()
        if state["phase"] != "trial" or (state["query"] and state["query"]["id"] != last):
            return state
        time.sleep(0.1)
    raise AssertionError("the robot never asked")


def _download(page, selector: str) -> list[dict[str, str]]:  # noqa: ANN001
    with page.expect_download() as info:
        page.click(selector)
    text = open(info.value.path(), encoding="utf-8").read()
    return list(csv.DictReader(io.StringIO(text)))


def test_experimenter_creates_study_watches_progress_and_exports(
    tmp_path, live_server, run_cli, browser
) -> None:
    data = tmp_path / "data"
    made = run_cli(
        "admin",
        "create",
        "--data-dir",
        str(data),
        "--username",
        "dana",
        "--password",
        "study-pass-1",
    )
    assert made.returncode == 0, made.stderr
    server = live_server(data, learner_factory=None, eval_episodes=0)
    page = browser.new_page(accept_downloads=True)
    page.on("dialog", lambda dialog: dialog.accept())

    page.goto(f"{server.url}/admin")
    expect(page).to_have_url(f"{server.url}/admin/login?next=/admin")
    page.fill("#username", "dana")
    page.fill("#password", "wrong-password")
    page.click("#login")
    expect(page.locator("#login-error")).to_be_visible()
    page.fill("#username", "dana")
    page.fill("#password", "study-pass-1")
    page.click("#login")
    expect(page.locator("h1")).to_have_text("Studies")

    page.click("#new-study")
    expect(page.locator("#label_2")).to_have_value("DREF")  # appendix defaults filled in
    expect(page.locator("#budget_0")).to_have_value("1250")
    assert "pressing the U key" in page.input_value("#instructions")
    page.fill("#name", "Reaching pilot")
    page.fill("#n_participants", "2")
    for i in range(3):
        page.fill(f"#budget_{i}", "3")
    page.fill("#instructions", page.input_value("#instructions") + "\n\nPilot run: take your time.")
    docs_screenshot(page, "study-form", full_page=True)
    page.click("#create")
    expect(page.locator("h1")).to_have_text("Reaching pilot")
    links = page.locator("#progress code.link").all_inner_texts()
    assert len(links) == 2
    token = links[0].rsplit("/p/", 1)[1]

    pressed: dict[int, str] = {}
    with httpx.Client(base_url=server.url, timeout=30) as http:
        page_html = http.get(f"/p/{token}").text
        assert "Pilot run: take your time." in page_html
        http.post(f"/p/{token}/api/start")
        state = _wait_query(http, token, None)
        # the dashboard shows live who is waited on
        row = page.locator(f"#progress tr:has(code:text('{token}'))")
        expect(row.locator(".waiting .badge.person")).to_be_visible(timeout=15_000)
        expect(row.locator(".phase")).to_contain_text("trial")
        docs_screenshot(page, "dashboard", full_page=True)
        # withdraw the second participant from the dashboard
        page.locator("#progress tr").nth(2).locator(".withdraw").click()
        expect(page.locator("#progress tr").nth(2).locator(".phase")).to_contain_text("withdrawn")

        keys = ["U", "T", "Y", "T"]
        last = None
        while state["phase"] != "survey":
            if state["phase"] == "trial_done":
                http.post(f"/p/{token}/api/next")
            else:
                q = state["query"]
                key = keys[len(pressed) % len(keys)]
                assert (
                    http.post(
                        f"/p/{token}/api/answer", json={"query_id": q["id"], "key": key}
                    ).status_code
                    == 200
                )
                pressed[q["id"]] = key
                last = q["id"]
            state = _wait_query(http, token, last)
        ratings = [
            {"trial": t, "question": q, "value": (t * 2 + i) % 5 + 1}
            for t in (1, 2, 3)
            for i, q in enumerate(("E", "I", "C"))
        ]
        res = http.post(
            f"/p/{token}/api/survey", json={"ratings": ratings, "comment": "Robot got better"}
        )
        assert res.status_code == 200

    expect(page.locator("#progress tr").nth(1).locator(".phase")).to_contain_text(
        "done", timeout=15_000
    )
    survey = _download(page, "#export-survey")
    got = {
        (int(r["trial"]), r["question"]): int(r["value"])
        for r in survey
        if r["question"] != "comment"
    }
    assert got == {(r["trial"], r["question"]): r["value"] for r in ratings}
    assert [r["text"] for r in survey if r["question"] == "comment"] == ["Robot got better"]
    assert {r["study"] for r in survey} == {"Reaching pilot"}
    assert {r["order"] for r in survey} == {"DREF|EF-50%|EF-25%"}

    responses = _download(page, "#export-responses")
    assert {int(r["query_id"]): r["key"] for r in responses if r["participant"] == "1"} == pressed
    assert all(r["shown_at"] and r["answered_at"] >= r["shown_at"] for r in responses)

    trials = _download(page, "#export-trials")
    mine = [r for r in trials if r["participant"] == "1"]
    assert [r["condition"] for r in mine] == ["DREF", "EF-50%", "EF-25%"]
    assert all(
        r["status"] == "done" and r["budget"] == "3" and float(r["T_seconds"]) > 0 for r in mine
    )
    assert sum(int(r["NFC"]) for r in mine) == sum(1 for k in pressed.values() if k == "Y")
    assert sum(int(r["answered"]) for r in mine) == len(pressed)
    assert [r["status"] for r in trials if r["participant"] == "2"] == ["cancelled"] * 3
    page.close()

"""The participant page polls with ``If-None-Match`` and gets 304s while nothing changes.

This is the page's fallback for when the server-sent events stream (``/api/events``) is
down: the stream is blocked here (the browser's requests to it fail), so the page polls.

A real server (``dualguide serve`` subprocess, SQLite file, worker processes running the
TEST-ONLY scripted learners of tests/app/scripted_learners.py, which ask through the real
web teacher) and a real headless Chromium running ``static/participant.js``. While a query
waits for the key, the state does not change: the page's polls must send the last ETag
and be answered 304, and the page must still show the query; after the key the next state
arrives with 200 and the page shows it.
"""

from __future__ import annotations

from playwright.sync_api import Response, expect

from bench.loopback import make_study


def test_page_polls_with_etag_and_keeps_showing_the_query(tmp_path, live_server, browser) -> None:
    data = tmp_path / "data"
    (token,) = make_study(data, "poll", guidance="evaluative", budget=40, participants=1)
    server = live_server(data)
    polls: list[tuple[int, str | None, str | None]] = []

    def seen(response: Response) -> None:
        if response.url.endswith("/api/state"):
            sent = response.request.headers.get("if-none-match")
            polls.append((response.status, sent, response.headers.get("etag")))

    page = browser.new_page()
    page.route("**/api/events", lambda route: route.abort())  # the stream is down
    page.on("response", seen)
    page.goto(f"{server.url}/p/{token}")
    page.click("#start")
    expect(page.locator("#trial-number")).to_have_text("1", timeout=30_000)
    page.wait_for_function(
        "() => { const s = document.getElementById('stage'); return s && s.dataset.query; }",
        timeout=60_000,
    )
    query = page.locator("#stage").get_attribute("data-query")
    start = len(polls)
    page.wait_for_timeout(2500)  # the query waits for the key: ~3 polls at 0.7 s
    waiting = polls[start:]
    assert len(waiting) >= 2
    assert all(status == 304 and sent for status, sent, _ in waiting), waiting
    assert all(sent == tag for _, sent, tag in waiting)
    assert page.locator("#stage").get_attribute("data-query") == query
    assert not page.locator(".answer").first.is_disabled()

    page.keyboard.press("Y")
    page.wait_for_function(
        "(q) => document.getElementById('stage')?.dataset.query !== q"
        " || document.getElementById('trial-done')",
        arg=query,
        timeout=60_000,
    )
    after = polls[start + len(waiting) :]
    assert any(status == 200 and tag != waiting[-1][2] for status, _, tag in after), after
    page.close()

"""The participant page learns of new queries by server-sent events, not by polling.

A real server (``dualguide serve`` subprocess, SQLite file, worker processes running the
TEST-ONLY scripted learners, which ask through the real web teacher) and a real headless
Chromium running ``static/participant.js``. With the stream open, the page reads
``/api/state`` only as its 5 s safety net, yet each answer is followed by the next query
on screen; the stream's events carry them.
"""

from __future__ import annotations

from playwright.sync_api import Request, expect

from bench.loopback import make_study


def test_page_gets_queries_pushed_and_barely_polls(tmp_path, live_server, browser) -> None:
    data = tmp_path / "data"
    (token,) = make_study(data, "push", guidance="evaluative", budget=30, participants=1)
    server = live_server(data)
    reads: list[str] = []

    def sent(request: Request) -> None:
        if "/api/" in request.url:
            reads.append(request.url.rsplit("/api/", 1)[1])

    page = browser.new_page()
    page.on("request", sent)
    page.goto(f"{server.url}/p/{token}")
    page.click("#start")
    expect(page.locator("#trial-number")).to_have_text("1", timeout=30_000)
    shown, waiting_polls = [], []
    for _ in range(3):
        page.wait_for_function(
            "(seen) => { const s = document.getElementById('stage');"
            " return s && s.dataset.query && !seen.includes(s.dataset.query); }",
            arg=shown,
            timeout=60_000,
        )
        shown.append(page.locator("#stage").get_attribute("data-query"))
        before = len(reads)
        page.wait_for_timeout(1500)  # waiting on the key: polling pages read twice here
        waiting_polls += [r for r in reads[before:] if r == "state"]
        page.keyboard.press("U")
    assert len(set(shown)) == 3
    assert reads.count("events") >= 1
    # 4.5 s of waiting spread over ~6 s: at most two 5 s safety-net polls (polling: ~6)
    assert len(waiting_polls) <= 2, reads
    page.close()

"""An open page whose query goes unanswered frees its worker slot; a key resumes the same query.

A real server (``dualguide serve`` subprocess, SQLite file, worker processes running the
scripted learners) with ``query_idle_s=2`` and one worker slot, a real headless Chromium.
Participant 1's page stays open on its first query and nobody answers it: after the idle
time the trial is "idle", its worker process is gone, the page says so, and participant
2's trial, queued for the slot, gets it. Participant 2 never answers either, so their
trial goes idle in turn. A key pressed on participant 1's page resumes the trial: the
same stored query is shown again with the same clip, a new worker (the learner started
again from its checkpoint) waits on it, and the key pressed for it is the answer the
learner takes: its next query follows, and no query was asked twice.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import httpx
from playwright.sync_api import Page, expect

from tests.polling import pid_alive, wait_until
from tests.studies import dref_study


def _trial(db_file: Path, token: str) -> tuple[int, str, int | None]:
    """(id, status, worker pid) of the participant's first trial."""
    con = sqlite3.connect(db_file, timeout=30)
    try:
        return con.execute(
            "select t.id, t.status, t.worker_pid from trial t join participant p "
            "on p.id = t.participant_id where p.token = ? and t.position = 0",
            (token,),
        ).fetchone()
    finally:
        con.close()


def _shown(page: Page) -> str:
    """The id of the query on the page ("" while none is)."""
    return page.evaluate("() => document.getElementById('stage')?.dataset.query")


def test_an_open_page_left_unanswered_frees_its_slot_and_resumes(
    tmp_path, live_server, browser
) -> None:
    data = tmp_path / "data"
    first, second = dref_study(data, "idle", budget=15, participants=2)
    server = live_server(data, query_idle_s=2, max_concurrent_learners=1, worker_nice=0)
    db_file = data / "dualguide.db"
    page = browser.new_page()
    page.goto(f"{server.url}/p/{first}")
    page.click("#start")
    page.wait_for_function("() => document.getElementById('stage')?.dataset.query", timeout=90_000)
    query = _shown(page)
    clip = page.evaluate("() => document.getElementById('clip-a')?.dataset.src")
    trial, _, pid = _trial(db_file, first)
    assert pid is not None
    with httpx.Client(base_url=server.url, timeout=10) as http:
        http.post(f"/p/{second}/api/start")  # queued: the one slot is participant 1's
        assert _trial(db_file, second)[1] == "queued"

        # nobody answers: the trial goes idle, its worker stops, the page says so
        expect(page.locator('#status[data-waiting="idle"]')).to_be_visible(timeout=60_000)
        expect(page.locator("#status-text")).to_contain_text("Paused")
        expect(page.locator("#resume")).to_be_visible()
        assert _shown(page) == ""
        assert _trial(db_file, first)[1] == "idle"
        wait_until(lambda: not pid_alive(pid), timeout=30)
        # ...and the slot goes to participant 2's queued trial, while the page stays open
        wait_until(lambda: _trial(db_file, second)[1] == "running", timeout=60)
        # participant 2 does not answer either: their trial gives the slot back in turn
        wait_until(
            lambda: http.get(f"/p/{second}/api/state").json()["trial"]["waiting_on"] == "idle",
            timeout=90,
        )

    # a key resumes participant 1's trial on the same query and clip, from a new worker
    page.keyboard.press("Space")
    page.wait_for_function(
        f"() => document.getElementById('stage')?.dataset.query === '{query}'", timeout=90_000
    )
    assert page.evaluate("() => document.getElementById('clip-a')?.dataset.src") == clip

    def answered() -> bool:
        """Press U for the query shown (a key on an idle page resumes it first)."""
        con = sqlite3.connect(db_file, timeout=30)
        try:
            done = con.execute("select key from response where query_id = ?", (int(query),))
            if done.fetchone() is not None:
                return True
        finally:
            con.close()
        if page.locator('#status[data-waiting="idle"]').is_visible():
            page.keyboard.press("Space")
        elif _shown(page) == query:
            page.keyboard.press("u")
        return False

    wait_until(answered, timeout=90)
    # the learner took that answer: its next query follows; nothing was asked twice
    page.wait_for_function(
        f"() => {{ const q = document.getElementById('stage')?.dataset.query;"
        f" return q && q !== '{query}'; }}",
        timeout=90_000,
    )
    assert _trial(db_file, first)[2] not in (None, pid)  # asked by a new worker
    con = sqlite3.connect(db_file, timeout=30)
    seqs = [
        r[0] for r in con.execute("select seq from query where trial_id = ? order by id", (trial,))
    ]
    key = con.execute("select key from response where query_id = ?", (int(query),)).fetchone()
    con.close()
    assert seqs == [0, 1], seqs
    assert key == ("U",)
    log = (data.parent / f"{data.name}-server.log").read_text()
    assert f"trial {trial} (participant " in log and "unanswered for 2 s" in log

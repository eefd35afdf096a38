"""The study analysis page in Chromium, on a study completed by ``dualguide bot`` participants.

A real server (``dualguide serve --demo`` in a subprocess, SQLite file, loopback), real
worker processes, six ``dualguide bot`` participants (random keys and random ratings) and
a seventh participant who never starts; then a real Chromium logs in, opens the analysis
page from the study dashboard, checks the sentences, the charts and the exclusions, and
downloads the statistics CSV.

Faked: the learners. The trials run the server's test-only scripted learners
(``tests/app/scripted_learners.py``, which ask through the real web teacher) because 18
trials of real SAC training on robosuite take many minutes on this 2-core machine; the
server's own tests cover the real learners. No e2e fixture of the server part existed when
this was written, so the server fixture lives here.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def _cli(*args: str, env: dict[str, str], timeout: float = 120) -> str:
    code = "from app.cli import main; main()"
    done = subprocess.run(
        [sys.executable, "-c", code, *args],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout, check=False,
    )  # fmt: skip
    assert done.returncode == 0, f"dualguide {' '.join(args)} failed:\n{done.stdout}\n{done.stderr}"
    return done.stdout


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def bot_study(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, str]]:
    """A running server whose demo study has 6 participants done by bots and 1 never started."""
    data = tmp_path_factory.mktemp("analysis-e2e")
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    env = {
        **os.environ,
        "DUALGUIDE_DATA_DIR": str(data),
        "DUALGUIDE_LEARNER_FACTORY": str(ROOT / "tests/app/scripted_learners.py"),
        "DUALGUIDE_DEMO_PARTICIPANTS": "7",
        "DUALGUIDE_DEMO_BUDGET": "10",
        "DUALGUIDE_MAX_CONCURRENT_LEARNERS": "2",
    }
    log = open(data / "server.log", "w")  # noqa: SIM115 (closed below)
    server = subprocess.Popen(
        [sys.executable, "-c", "from app.cli import main; main()", "serve", "--demo",
         "--port", str(port)],
        cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 90
        while True:
            try:
                if httpx.get(f"{base}/admin/login", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            assert server.poll() is None, (data / "server.log").read_text()
            assert time.monotonic() < deadline, "the server did not start within 90 s"
            time.sleep(0.3)
        lines = _cli("links", "--base-url", base, env=env).splitlines()
        links = [line.split("\t")[2] for line in lines if line and not line.startswith("#")]
        assert len(links) == 7
        bots = [arg for link in links[:6] for arg in ("--link", link)]
        _cli("bot", "--url", base, "--teacher", "random", "--seed", "3", "--timeout", "240",
             *bots, env=env, timeout=300)  # fmt: skip
        username, password = (data / "demo-admin.txt").read_text().split("\n")[:2]
        yield {"base": base, "username": username, "password": password, "data": str(data)}
    finally:
        server.terminate()
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
        log.close()


def test_analysis_page_in_chromium(bot_study: dict[str, str], tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    base = bot_study["base"]
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(accept_downloads=True)
            page.goto(f"{base}/admin/studies/1/analysis")
            assert "/admin/login" in page.url  # experimenter only
            page.fill("#username", bot_study["username"])
            page.fill("#password", bot_study["password"])
            page.click("#login")
            page.goto(f"{base}/admin/studies/1")
            page.click("#analysis-link")
            page.wait_for_selector("#sentences")
            assert page.url.endswith("/admin/studies/1/analysis")

            sentences = page.locator("#sentences li")
            assert sentences.count() == 5
            keys = [sentences.nth(i).get_attribute("data-measure") for i in range(5)]
            assert keys == ["T", "NFC", "E", "I", "C"]
            for i in range(5):
                text = sentences.nth(i).inner_text()
                assert "three algorithms (F(2, 10) = " in text, text
            # Every chart image decoded in the browser.
            charts = page.locator("img.chart")
            assert charts.count() == 5
            widths = charts.evaluate_all("imgs => imgs.map(i => i.complete && i.naturalWidth)")
            assert all(w and w > 100 for w in widths), widths
            # Participant 7 never started: listed with why, not silently dropped.
            exclusions = page.locator("#measure-T .exclusions").inner_text()
            assert "participant 7: no data (phase instructions, 0 of 3 trials done)" in exclusions
            assert page.locator("#order-table tbody tr").count() == 5
            assert "Every condition appears equally often at every trial position." in (
                page.locator("#order-check").inner_text()
            )

            with page.expect_download() as info:
                page.click("#statistics-csv")
            path = tmp_path / "statistics.csv"
            info.value.save_as(path)
        finally:
            browser.close()

    stats = pd.read_csv(path)
    anova = stats[(stats.kind == "anova") & (stats.analysis == "condition")]
    assert list(anova.measure) == ["T", "NFC", "E", "I", "C"]
    assert (anova.n == 6).all() and (anova.df1 == 2).all() and (anova.df2 == 10).all()
    assert set(stats.loc[stats.kind == "excluded", "condition"].astype(str)) == {"7"}

"""The study analysis page in Chromium, on a study completed by ``dualguide bot`` participants.

Uses the shared fixtures of ``tests/conftest.py``: ``live_server`` (``dualguide serve
--demo`` in a subprocess: real SQLite file, real worker processes, loopback), ``run_cli``
and ``browser`` (Debian Chromium). Six ``dualguide bot`` participants (random keys and
random ratings) finish the demo study; a seventh never starts. Chromium logs in, opens the
analysis page from the study dashboard, checks sentences, charts, exclusions and the order
check, and downloads the statistics CSV.

Faked: the learners. The trials run the server's test-only scripted learners
(``tests/app/scripted_learners.py``, the fixture's default; they ask through the real web
teacher) because 18 trials of real SAC training take many minutes on this 2-core machine;
the server's own browser tests run the real learners.
"""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd

from tests.docs_screenshots import docs_screenshot

APPENDIX_STYLE = re.compile(
    r"There is (a|no) significant difference (between|among) three algorithms "
    r"\(F\((2, 10|\d\.\d\d, \d+\.\d\d)\) = \d+\.\d\d, p (= |< )\.\d{3}"
)


def test_analysis_page_on_a_bot_study(live_server, run_cli, browser, tmp_path: Path) -> None:
    server = live_server(
        tmp_path / "data", demo=True, demo_participants=7, demo_budget=5,
        max_concurrent_learners=2,
    )  # fmt: skip
    links = server.links()
    assert len(links) == 7
    bots = [arg for link in links[:6] for arg in ("--link", link)]
    done = run_cli(
        "bot", "--url", server.url, "--teacher", "random", "--seed", "3", "--timeout", "240",
        *bots, env=server.env,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.count("3 trials") == 6
    username, password = (server.data_dir / "demo-admin.txt").read_text().split("\n")[:2]

    context = browser.new_context(accept_downloads=True)
    try:
        page = context.new_page()
        page.goto(f"{server.url}/admin/studies/1/analysis")
        assert "/admin/login" in page.url  # experimenter only
        page.fill("#username", username)
        page.fill("#password", password)
        page.click("#login")
        page.goto(f"{server.url}/admin/studies/1")
        page.click("#analysis-link")
        page.wait_for_selector("#sentences")
        assert page.url.endswith("/admin/studies/1/analysis")

        sentences = page.locator("#sentences li")
        assert sentences.count() == 5
        keys = [sentences.nth(i).get_attribute("data-measure") for i in range(5)]
        assert keys == ["T", "NFC", "E", "I", "C"]
        for i in range(5):
            text = sentences.nth(i).inner_text()
            # F(2, 10), or its Greenhouse-Geisser corrected dfs when Mauchly rejects sphericity
            assert APPENDIX_STYLE.search(text), text
        charts = page.locator("img.chart")
        assert charts.count() == 5
        widths = charts.evaluate_all("imgs => imgs.map(i => i.complete && i.naturalWidth)")
        assert all(w and w > 100 for w in widths), widths  # every chart decoded
        # Participant 7 never started: listed with why, not silently dropped.
        exclusions = page.locator("#measure-T .exclusions").inner_text()
        assert "participant 7: no data (phase instructions, 0 of 3 trials done)" in exclusions
        assert page.locator("#order-table tbody tr").count() == 5
        assert "Every condition appears equally often at every trial position." in (
            page.locator("#order-check").inner_text()
        )
        docs_screenshot(page, "analysis")
        with page.expect_download() as info:
            page.click("#statistics-csv")
        path = tmp_path / "statistics.csv"
        info.value.save_as(path)
    finally:
        context.close()

    stats = pd.read_csv(path, dtype={"subject": str})
    anova = stats[(stats.kind == "anova") & (stats.analysis == "condition")]
    assert list(anova.measure) == ["T", "NFC", "E", "I", "C"]
    assert (anova.n == 6).all() and (anova.df1 == 2).all() and (anova.df2 == 10).all()
    assert set(stats.loc[stats.kind == "excluded", "subject"]) == {"7"}

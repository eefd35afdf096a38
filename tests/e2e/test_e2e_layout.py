"""The trial page fits one screen: clips, question and answer buttons without scrolling.

Real server (scripted learners, whose clips are 4:3 like the tasks'), real Chromium, at a
1280x720 window and at a 390x844 phone viewport with touch; on the phone the answer is
given by tapping a button (the buttons are the keys).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from app.core.config import Settings
from app.db import make_engine, make_sessionmaker, upgrade_to_head
from app.services.studies import StudySpec, create_study

VIEWPORTS = {"desktop": (1280, 720, False), "phone": (390, 844, True)}


def _tokens(data_dir: Path, guidance: str) -> list[str]:
    settings = Settings(data_dir=data_dir).resolved()
    upgrade_to_head(settings.database_url)
    with make_sessionmaker(make_engine(settings.database_url))() as db:
        spec = StudySpec(
            name=f"layout {guidance}", task="reaching-sim", guidance=guidance, budget=60,
            n_participants=2,
        )  # fmt: skip
        study = create_study(db, spec)
        db.commit()
        return [p.token for p in study.participants]


def _fits(page) -> dict:  # noqa: ANN001
    return page.evaluate(
        """() => {
        const vh = innerHeight, vw = innerWidth;
        const boxes = [...document.querySelectorAll('.answer, .clip video, #status')]
          .map(e => e.getBoundingClientRect());
        return {vh, vw, scroll: document.documentElement.scrollHeight,
                bottom: Math.max(...boxes.map(b => b.bottom)),
                right: Math.max(...boxes.map(b => b.right)),
                top: Math.min(...boxes.map(b => b.top))};
        }"""
    )


@pytest.mark.parametrize("guidance", ["evaluative", "preference"])
def test_trial_fits_the_screen_on_desktop_and_phone(tmp_path, live_server, browser, guidance):
    data = tmp_path / "data"
    tokens = _tokens(data, guidance)
    server = live_server(data)
    for (name, (width, height, touch)), token in zip(VIEWPORTS.items(), tokens, strict=True):
        context = browser.new_context(
            viewport={"width": width, "height": height}, has_touch=touch, is_mobile=touch
        )
        page = context.new_page()
        page.goto(f"{server.url}/p/{token}")
        page.click("#start")
        page.wait_for_selector("#stage.has-clip", timeout=60_000)
        page.wait_for_function("() => !document.querySelector('.answer').disabled", timeout=60_000)
        box = _fits(page)
        assert box["bottom"] <= box["vh"], (name, box)  # the buttons are above the fold
        assert box["right"] <= box["vw"] and box["top"] >= 0, (name, box)
        assert box["scroll"] <= box["vh"] + 1, (name, box)  # nothing to scroll to
        if touch:
            query = page.locator("#stage").get_attribute("data-query")
            page.locator(".answer").first.tap()
            page.wait_for_function(
                "(q) => document.getElementById('trial-done') || "
                "document.getElementById('stage')?.dataset.query !== q",
                arg=query,
                timeout=60_000,
            )
        context.close()

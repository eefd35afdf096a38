"""Screenshots for the documentation, taken by the browser tests that visit those pages.

    DUALGUIDE_DOCS_SCREENSHOTS=1 bash scripts/dev.sh test tests/e2e/test_e2e_experimenter.py \
        tests/e2e/test_analysis_page_e2e.py tests/e2e/test_e2e_participant.py

With that variable set, ``docs_screenshot(page, name)`` writes ``docs/img/<name>.png``, the
images ``docs/first-study.md`` shows; without it, it does nothing, so an ordinary test run
leaves the committed images as they are.
"""

from __future__ import annotations

import os
from pathlib import Path

IMAGES = Path(__file__).resolve().parent.parent / "docs" / "img"


def docs_screenshot(page, name: str, full_page: bool = False) -> Path | None:  # noqa: ANN001
    """Write the page as ``docs/img/<name>.png`` when asked to (``DUALGUIDE_DOCS_SCREENSHOTS``)."""
    if os.environ.get("DUALGUIDE_DOCS_SCREENSHOTS", "") in ("", "0"):
        return None
    IMAGES.mkdir(parents=True, exist_ok=True)
    path = IMAGES / f"{name}.png"
    page.screenshot(path=str(path), full_page=full_page)
    return path

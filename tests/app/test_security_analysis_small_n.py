"""The analysis page and statistics CSV answer 200 for a three-condition study with two
complete participants, and say what is missing (``pingouin.sphericity`` divides by zero
there, so the page must not call it).

Against ``dualguide serve`` on loopback with two scripted participants (``run_bot``).
"""

from __future__ import annotations

import csv
import io

from experimenter_login import logged_in, new_study, serve

from app.bot import run_bot


def test_analysis_with_two_participants_of_three_conditions(tmp_path, live_server) -> None:
    server, data = serve(live_server, tmp_path)
    with logged_in(server.url, "exp", "password1") as admin:
        links = new_study(admin, name="two", budget=10, n_participants=3)["links"]
        # one participant: the page already said so
        run_bot(server.url, links[0], teacher="random", timeout_s=120, seed=1)
        page = admin.get("/admin/studies/1/analysis")
        assert page.status_code == 200
        assert "not enough complete participants" in page.text and "1 more" in page.text

        run_bot(server.url, links[1], teacher="random", timeout_s=120, seed=2)
        page = admin.get("/admin/studies/1/analysis")
        assert page.status_code == 200, page.text[-2000:]
        assert "sphericity not tested" in page.text
        assert "there are 2, 1 more needed" in page.text
        assert "F(2, 2)" in page.text  # the omnibus test is reported, uncorrected

        stats = admin.get("/admin/studies/1/analysis/statistics.csv")
        assert stats.status_code == 200
        rows = list(csv.DictReader(io.StringIO(stats.text)))
        assert rows and any(r.get("df2") in ("2", "2.0") for r in rows)

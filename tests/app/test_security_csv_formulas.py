"""Every CSV export neutralises spreadsheet formulas: a text cell starting with = + - @ tab
or CR gets a leading apostrophe, numbers stay numbers (DESIGN.md "Security",
"CSV exports"); ``dualguide bot --comment TEXT`` submits that survey comment.

Against ``dualguide serve`` on loopback: two scripted participants (the CLI bot with
``--comment "=1+1"`` and the bot function with a ``=HYPERLINK`` comment) in a study whose
condition labels start with = + @; then the web's survey, responses, trials and
statistics exports and the CLI's ``export`` and ``analyze --out``. A raw comment would be
a live formula in the experimenter's spreadsheet.
"""

from __future__ import annotations

import csv
import io

from experimenter_login import logged_in, serve

from app.bot import run_bot
from app.services.csv_safe import FORMULA_STARTS
from tests import pg

HYPERLINK = '=HYPERLINK("http://evil.example/?leak="&A1,"click")'
LABELS = ["=A", "+B", "@C"]


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _assert_safe(text: str, where: str) -> list[dict[str, str]]:
    """No cell a spreadsheet would run: a formula start only on plain numbers."""
    rows = list(csv.reader(io.StringIO(text)))
    assert len(rows) > 1, where
    for row in rows:
        for cell in row:
            if cell.startswith(FORMULA_STARTS):
                assert _is_number(cell), f"{where}: formula cell {cell!r}"
    return list(csv.DictReader(io.StringIO(text)))


def test_exports_neutralise_formulas(tmp_path, live_server, run_cli) -> None:
    server, data = serve(live_server, tmp_path)
    conditions = [
        {"label": label, "algo": algo, "budget": 10}
        for label, algo in zip(LABELS, ["ef-50", "ef-25", "dref"], strict=True)
    ]
    with logged_in(server.url, "exp", "password1") as admin:
        res = admin.post(
            "/admin/api/studies",
            json={"name": "formulas", "conditions": conditions, "n_participants": 2},
        )
        assert res.status_code == 200, res.text
        links = res.json()["links"]

        bot = run_cli(
            "bot",
            "--url",
            server.url,
            "--link",
            links[0],
            "--teacher",
            "random",
            "--comment",
            "=1+1",
            "--timeout",
            "120",
        )
        assert bot.returncode == 0, bot.stdout + bot.stderr
        run_bot(server.url, links[1], teacher="random", timeout_s=120, seed=3, comment=HYPERLINK)

        # the comments are stored exactly as given
        con = pg.connect(data)
        stored = [
            r[0]
            for r in con.execute(
                "select text from survey_answer where question = 'comment' order by id"
            )
        ]
        con.close()
        assert stored == ["=1+1", HYPERLINK]

        web = {}
        for what in ("survey", "responses", "trials"):
            res = admin.get(f"/admin/studies/1/export/{what}.csv")
            assert res.status_code == 200
            web[what] = _assert_safe(res.text, f"web {what}")
        res = admin.get("/admin/studies/1/analysis/statistics.csv")
        assert res.status_code == 200, res.text
        stats = _assert_safe(res.text, "web statistics")

    comments = [r["text"] for r in web["survey"] if r["question"] == "comment"]
    assert comments == ["'=1+1", "'" + HYPERLINK]
    assert {r["condition"] for r in web["trials"]} == {"'" + label for label in LABELS}
    assert all(r["order"].startswith("'") for r in web["trials"])
    answers = {r["answer"] for r in web["responses"]}
    assert answers and answers <= {"1", "0", "-1"}  # numbers are not touched
    assert any(cell.startswith("'=A") for row in stats for cell in row.values() if cell)

    for what in ("survey", "responses", "trials"):
        out = tmp_path / f"{what}.csv"
        done = run_cli("export", "--data-dir", str(data), "--what", what, "--out", str(out))
        assert done.returncode == 0, done.stderr
        assert _assert_safe(out.read_text(), f"cli {what}") == web[what]
    out = tmp_path / "statistics.csv"
    done = run_cli("analyze", "--data-dir", str(data), "--study", "formulas", "--out", str(out))
    assert done.returncode == 0, done.stdout + done.stderr
    _assert_safe(out.read_text(), "cli statistics")

"""``dualguide bot`` completes the demo study for 6 participants (real learners, tiny budgets).

``dualguide serve --demo`` in a subprocess (the README's first command, with
``DUALGUIDE_DEMO_BUDGET=1`` steps per trial and no final policy evaluation), the real
EF-50% / EF-25% / DREF learners on Reaching-Sim in worker processes, six scripted
participants doing the page's HTTP calls; then the CLI exports are checked.
"""

from __future__ import annotations

import csv


def test_bot_completes_demo_study_for_six_participants(tmp_path, live_server, run_cli) -> None:
    data = tmp_path / "data"
    server = live_server(
        data,
        demo=True,
        learner_factory=None,
        demo_budget=1,
        eval_episodes=0,
        max_concurrent_learners=3,
    )
    links = server.links()
    assert len(links) == 6 and "password" in server.output
    args = ["bot", "--url", server.url, "--teacher", "oracle", "--timeout", "400"]
    for link in links:
        args += ["--link", link]
    done = run_cli(*args, timeout=450)
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.count("done ") == 6

    listed = run_cli("links", "--data-dir", str(data))
    assert listed.returncode == 0 and listed.stdout.count("\tdone\t") == 6
    for what in ("trials", "survey", "responses"):
        out = tmp_path / f"{what}.csv"
        res = run_cli("export", "--data-dir", str(data), "--what", what, "--out", str(out))
        assert res.returncode == 0, res.stderr
    trials = list(csv.DictReader((tmp_path / "trials.csv").open()))
    assert len(trials) == 18 and {t["status"] for t in trials} == {"done"}
    assert {t["condition"] for t in trials} == {"EF-50%", "EF-25%", "DREF"}
    assert all(int(t["steps"]) == 1 for t in trials)
    survey = list(csv.DictReader((tmp_path / "survey.csv").open()))
    assert len(survey) == 6 * 10 and {r["value"] for r in survey if r["question"] != "comment"} == {
        "4"
    }
    responses = list(csv.DictReader((tmp_path / "responses.csv").open()))
    assert responses and all(r["key"] == "U" for r in responses)  # the oracle's default key
    orders = {t["participant"]: t["order"] for t in trials}
    assert orders["1"] == "DREF|EF-50%|EF-25%" and orders["6"] == "EF-25%|EF-50%|DREF"


def test_cli_user_mistakes_give_clear_errors(tmp_path, run_cli) -> None:
    res = run_cli(
        "export", "--data-dir", str(tmp_path / "none"), "--what", "bogus", "--out", "x.csv"
    )
    assert res.returncode == 2 and "choose one of survey, responses, trials" in res.stderr
    res = run_cli("links", "--data-dir", str(tmp_path / "none"))
    assert (
        res.returncode == 2 and "no study database" in res.stderr and "Traceback" not in res.stderr
    )
    res = run_cli("bot", "--url", "http://127.0.0.1:9", "--link", "abc")
    assert res.returncode == 1 and "cannot reach" in res.stderr and "Traceback" not in res.stderr
    admin = ("admin", "create", "--data-dir", str(tmp_path / "d"), "--username", "a")
    res = run_cli(*admin, "--password", "short")
    assert res.returncode == 2 and "at least 8 characters" in res.stderr
    res = run_cli(*admin, "--password", "long-enough")
    assert res.returncode == 0 and "ready" in res.stdout

"""The security checks a lab can see from outside, against ``dualguide serve --demo``
(real learners, tiny budgets): the demo's printed login and links, two scripted
participants, then

- a cookie replayed after logout gets 401;
- a logged-in POST without the CSRF token gets 403;
- a 1 MB body to a participant endpoint gets 413;
- participant pages carry CSP, nosniff, frame-ancestors and no-referrer;
- a bot's comment ``=1+1`` is exported as ``'=1+1``;
- the analysis page answers 200 with two participants;
- the 21st wrong login in a minute gets 429 (last: it locks this address out).
"""

from __future__ import annotations

import csv
import io
import re

import httpx
from experimenter_login import logged_in, page_token


def test_must_show_against_serve_demo(tmp_path, live_server, run_cli) -> None:
    data = tmp_path / "data"
    server = live_server(
        data, demo=True, learner_factory=None, demo_budget=1, eval_episodes=0, demo_participants=2
    )
    user, password = re.search(r"user (\S+)  password (\S+)", server.output).groups()
    links = server.links()
    assert len(links) == 2

    # participant pages' headers
    page = httpx.get(links[0])
    csp = page.headers["content-security-policy"]
    assert (
        "script-src 'self'" in csp and "unsafe-inline'; img" not in csp.split("script-src")[1][:30]
    )
    assert "frame-ancestors 'none'" in csp
    assert page.headers["x-content-type-options"] == "nosniff"
    assert page.headers["referrer-policy"] == "no-referrer"

    # 1 MB to a participant endpoint
    token = links[0].rsplit("/p/", 1)[1]
    res = httpx.post(
        f"{server.url}/p/{token}/api/answer",
        content=b"{" + b" " * 1_000_000 + b"}",
        headers={"Content-Type": "application/json"},
    )
    assert res.status_code == 413

    # two scripted participants; the first says =1+1
    done = run_cli(
        "bot",
        "--url",
        server.url,
        "--link",
        links[0],
        "--comment",
        "=1+1",
        "--timeout",
        "300",
        timeout=360,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    done = run_cli("bot", "--url", server.url, "--link", links[1], "--timeout", "300", timeout=360)
    assert done.returncode == 0, done.stdout + done.stderr

    with logged_in(server.url, user, password) as admin:
        csrf = admin.headers.pop("X-CSRF-Token")
        # logged in, no CSRF token: 403 (and nothing changes)
        res = admin.post("/admin/api/studies", json={"name": "no token"})
        assert res.status_code == 403
        survey = admin.get("/admin/studies/1/export/survey.csv")
        comments = [
            r["text"]
            for r in csv.DictReader(io.StringIO(survey.text))
            if r["question"] == "comment"
        ]
        assert "'=1+1" in comments and "=1+1" not in comments
        analysis = admin.get("/admin/studies/1/analysis")
        assert analysis.status_code == 200 and "sphericity not tested" in analysis.text
        cookie = admin.cookies.get("dualguide_session")
        res = admin.post("/admin/logout", data={"csrf_token": csrf})
        assert res.status_code == 303
    replay = httpx.get(
        f"{server.url}/admin/api/studies/1/progress", cookies={"dualguide_session": cookie}
    )
    assert replay.status_code == 401

    with httpx.Client(base_url=server.url, timeout=30) as client:
        form = page_token(client.get("/admin/login").text)
        codes = [
            client.post(
                "/admin/login",
                data={"username": user, "password": f"wrong-{i}", "csrf_token": form},
            ).status_code
            for i in range(21)
        ]
    assert codes[:20] == [401] * 20 and codes[20] == 429

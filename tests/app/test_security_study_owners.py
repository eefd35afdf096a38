"""Studies belong to the experimenter who created them: another experimenter gets 404 for
the study, its progress, exports, analysis and participants, unless the owner adds them as
a collaborator on the study page. ``/docs`` and
``/openapi.json`` are for logged-in experimenters only.

Against ``dualguide serve`` on loopback: no experimenter sees or withdraws in another's
study, and the API description is not public.
"""

from __future__ import annotations

import httpx
from experimenter_login import add_experimenter, logged_in, page_token


def test_other_experimenters_get_404_until_added(tmp_path, live_server) -> None:
    data = tmp_path / "data"
    add_experimenter(data, "ann", "password1")
    add_experimenter(data, "ben", "password2")
    server = live_server(data)
    with (
        logged_in(server.url, "ann", "password1") as ann,
        logged_in(server.url, "ben", "password2") as ben,
    ):
        res = ann.post("/admin/api/studies", json={"name": "ann's study", "n_participants": 1})
        study = res.json()["id"]
        pid = ann.get(f"/admin/api/studies/{study}/progress").json()["participants"][0]["id"]
        paths = [
            f"/admin/studies/{study}",
            f"/admin/api/studies/{study}/progress",
            f"/admin/studies/{study}/export/survey.csv",
            f"/admin/studies/{study}/analysis",
            f"/admin/studies/{study}/analysis/statistics.csv",
        ]
        for path in paths:
            assert ann.get(path).status_code == 200, path
            assert ben.get(path).status_code == 404, path
        assert "ann&#39;s study" not in ben.get("/admin").text
        assert "ann&#39;s study" in ann.get("/admin").text
        assert ben.post(f"/admin/api/participants/{pid}/withdraw").status_code == 404
        # only the owner may add collaborators
        res = ben.post(f"/admin/studies/{study}/collaborators", data={"username": "ben"})
        assert res.status_code == 404

        dashboard = ann.get(f"/admin/studies/{study}").text
        res = ann.post(
            f"/admin/studies/{study}/collaborators",
            data={"username": "ben", "csrf_token": page_token(dashboard)},
            follow_redirects=True,
        )
        assert res.status_code == 200 and "<b>ben</b>" in res.text  # (redirect followed)
        for path in paths:
            assert ben.get(path).status_code == 200, path
        assert "ann&#39;s study" in ben.get("/admin").text
        # a collaborator is not the owner: cannot add others
        add_experimenter(data, "cat", "password3")
        res = ben.post(f"/admin/studies/{study}/collaborators", data={"username": "cat"})
        assert res.status_code == 403
        res = ann.post(f"/admin/studies/{study}/collaborators", data={"username": "nobody"})
        assert res.status_code == 404


def test_api_description_needs_a_login(tmp_path, live_server) -> None:
    data = tmp_path / "data"
    add_experimenter(data, "ann", "password1")
    server = live_server(data)
    assert httpx.get(f"{server.url}/openapi.json").status_code == 401
    assert httpx.get(f"{server.url}/redoc").status_code == 404
    page = httpx.get(f"{server.url}/docs", headers={"Accept": "text/html"})
    assert page.status_code == 303 and page.headers["location"].startswith("/admin/login")
    with logged_in(server.url, "ann", "password1") as ann:
        schema = ann.get("/openapi.json")
        assert schema.status_code == 200 and "/p/{token}/api/answer" in schema.json()["paths"]
        docs = ann.get("/docs")
        assert docs.status_code == 200 and "/admin/api/studies" in docs.text


def test_study_create_on_the_command_line_takes_an_owner(tmp_path, live_server, run_cli) -> None:
    import json
    import os

    data = tmp_path / "data"
    add_experimenter(data, "ann", "password1")
    add_experimenter(data, "ben", "password2")
    spec = tmp_path / "study.json"
    spec.write_text(json.dumps({"name": "from the shell", "n_participants": 1}))
    env = {k: v for k, v in os.environ.items() if not k.startswith("DUALGUIDE_")}
    env["DUALGUIDE_PUBLIC_URL"] = "https://study.lab.example"
    base = ["study", "create", "--file", str(spec), "--data-dir", str(data)]
    res = run_cli(*base, "--owner", "nobody", env=env)
    assert res.returncode == 2 and "no experimenter 'nobody'" in res.stderr
    res = run_cli(*base, "--owner", "ann", env=env)
    assert res.returncode == 0, res.stderr
    assert "\thttps://study.lab.example/p/" in res.stdout
    server = live_server(data)
    with (
        logged_in(server.url, "ann", "password1") as ann,
        logged_in(server.url, "ben", "password2") as ben,
    ):
        assert ann.get("/admin/studies/1").status_code == 200
        assert ben.get("/admin/studies/1").status_code == 404


def test_a_refused_form_post_answers_a_page_to_a_browser(tmp_path, live_server) -> None:
    data = tmp_path / "data"
    add_experimenter(data, "ann", "password1")
    server = live_server(data)
    with logged_in(server.url, "ann", "password1") as ann:
        ann.post("/admin/api/studies", json={"name": "s", "n_participants": 1})
        page = ann.get("/admin/studies/1").text
        res = ann.post(
            "/admin/studies/1/collaborators",
            data={"username": "nobody", "csrf_token": page_token(page)},
            headers={"Accept": "text/html"},
        )
        assert res.status_code == 404 and "text/html" in res.headers["content-type"]
        assert "no experimenter with that username" in res.text

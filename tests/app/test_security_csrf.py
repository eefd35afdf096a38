"""Every state-changing experimenter request needs the CSRF token and this site's Origin,
login and logout included (DESIGN.md "Security", "CSRF").

Against ``dualguide serve`` on loopback; a route walk over the in-process app checks that
no state-changing ``/admin`` route lacks the check. Without it, any site could make a
logged-in browser create studies, withdraw participants or log in.
"""

from __future__ import annotations

import httpx
from experimenter_login import logged_in, page_token, serve

from app.core.csrf import csrf_protect
from app.main import discover_routers

STUDY = {"name": "csrf", "budget": 5, "n_participants": 1}


def test_token_and_origin_are_required(tmp_path, live_server) -> None:
    server, data = serve(live_server, tmp_path)
    own = server.url
    with logged_in(server.url, "exp", "password1") as client:
        token = client.headers.pop("X-CSRF-Token")
        # JSON API: no token, a wrong token, a foreign origin: 403, nothing created
        assert client.post("/admin/api/studies", json=STUDY).status_code == 403
        wrong = {"X-CSRF-Token": "0" * 64}
        assert client.post("/admin/api/studies", json=STUDY, headers=wrong).status_code == 403
        evil = {"X-CSRF-Token": token, "Origin": "http://evil.example"}
        res = client.post("/admin/api/studies", json=STUDY, headers=evil)
        assert res.status_code == 403 and "cross-site" in res.json()["detail"]
        evil_ref = {"X-CSRF-Token": token, "Referer": "http://evil.example/page"}
        assert client.post("/admin/api/studies", json=STUDY, headers=evil_ref).status_code == 403
        null = {"X-CSRF-Token": token, "Origin": "null"}
        assert client.post("/admin/api/studies", json=STUDY, headers=null).status_code == 403
        # with the token (and this site's Origin, as a browser sends it): created
        ok = {"X-CSRF-Token": token, "Origin": own}
        res = client.post("/admin/api/studies", json=STUDY, headers=ok)
        assert res.status_code == 200, res.text
        pid = client.get("/admin/api/studies/1/progress").json()["participants"][0]["id"]

        # the form post of the study page: its hidden field is the token
        form = {
            "name": "csrf form",
            "n_participants": "1",
            "task": "reaching-sim",
            "guidance": "evaluative",
        }
        assert client.post("/admin/studies", data=form).status_code == 403
        page = client.get("/admin/studies/new").text
        res = client.post("/admin/studies", data={**form, "csrf_token": page_token(page)})
        assert res.status_code == 303, res.text
        # withdraw (admin.js's call) and the collaborator form
        withdraw = f"/admin/api/participants/{pid}/withdraw"
        assert client.post(withdraw).status_code == 403
        assert client.post(withdraw, headers=ok).status_code == 200
        res = client.post("/admin/studies/1/collaborators", data={"username": "nobody"})
        assert res.status_code == 403
        # logout without the token does not log out
        assert client.post("/admin/logout").status_code == 403
        assert client.get("/admin/api/studies/1/progress").status_code == 200
        res = client.post("/admin/logout", data={"csrf_token": token}, headers={"Origin": own})
        assert res.status_code == 303
        assert client.get("/admin/api/studies/1/progress").status_code == 401


def test_login_form_needs_its_token_and_origin(tmp_path, live_server) -> None:
    server, data = serve(live_server, tmp_path)
    creds = {"username": "exp", "password": "password1"}
    with httpx.Client(base_url=server.url, timeout=10) as client:
        # a login posted from elsewhere (no login page fetched, no token): refused
        res = client.post("/admin/login", data=creds)
        assert res.status_code == 403 and "CSRF" in res.json()["detail"]
        token = page_token(client.get("/admin/login").text)
        res = client.post(
            "/admin/login",
            data={**creds, "csrf_token": token},
            headers={"Origin": "http://evil.example"},
        )
        assert res.status_code == 403
        assert "dualguide_session" not in client.cookies
        # a token bound to another browser's pre-login cookie does not fit this one
        with httpx.Client(base_url=server.url, timeout=10) as other:
            foreign = page_token(other.get("/admin/login").text)
        assert client.post("/admin/login", data={**creds, "csrf_token": foreign}).status_code == 403
        res = client.post(
            "/admin/login", data={**creds, "csrf_token": token}, headers={"Origin": server.url}
        )
        assert res.status_code == 303 and "dualguide_session" in client.cookies


def test_every_state_changing_admin_route_checks_csrf() -> None:
    unsafe = []
    for router in discover_routers():  # every page and API of the server
        shared = [d.dependency for d in router.dependencies]
        for route in router.routes:
            methods = getattr(route, "methods", set()) or set()
            if methods - {"GET", "HEAD", "OPTIONS"} and route.path.startswith("/admin"):
                unsafe.append(route.path)
                own = [d.dependency for d in getattr(route, "dependencies", [])]
                assert csrf_protect in shared + own, f"{route.path} has no CSRF check"
    # login, logout, study form, study API, withdraw, collaborators (at least)
    assert len(unsafe) >= 6, unsafe

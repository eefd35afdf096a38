"""Experimenter logins are server-side rows: logout and a new password revoke them at once,
and they expire (DESIGN.md "Security", "Sessions").

Against ``dualguide serve`` on loopback. A signed cookie alone would not do: a copy taken
before logout would still work afterwards, and a password change would log nobody out.
"""

from __future__ import annotations

import time

import httpx
from experimenter_login import logged_in, page_token, serve

PROGRESS = "/admin/api/studies/1/progress"


def _replay(url: str, cookies: httpx.Cookies) -> httpx.Response:
    with httpx.Client(base_url=url, cookies=cookies, timeout=10) as other:
        return other.get("/admin", headers={"Accept": "application/json"})


def test_logout_and_new_password_revoke_logins_at_once(tmp_path, live_server, run_cli) -> None:
    server, data = serve(live_server, tmp_path, session_max_age_s=3)

    with logged_in(server.url, "exp", "password1") as client:
        cookie = client.cookies.get("dualguide_session")
        assert cookie and len(cookie) >= 40
        kept = httpx.Cookies({"dualguide_session": cookie})
        assert _replay(server.url, kept).status_code == 200
        res = client.post("/admin/logout", data={"csrf_token": client.headers["X-CSRF-Token"]})
        assert res.status_code in (200, 303)
        # the copy taken before the logout is worth nothing now
        assert _replay(server.url, kept).status_code == 401

    # a new password (``admin create`` again) logs out every session of that experimenter
    with logged_in(server.url, "exp", "password1") as client:
        kept = httpx.Cookies({"dualguide_session": client.cookies.get("dualguide_session")})
        assert _replay(server.url, kept).status_code == 200
        done = run_cli(
            "admin",
            "create",
            "--data-dir",
            str(data),
            "--username",
            "exp",
            "--password-stdin",
            input_text="password2\n",
        )
        assert done.returncode == 0, done.stderr
        assert _replay(server.url, kept).status_code == 401

    # logins expire (session_max_age_s=3 here)
    with logged_in(server.url, "exp", "password2") as client:
        kept = httpx.Cookies({"dualguide_session": client.cookies.get("dualguide_session")})
        assert _replay(server.url, kept).status_code == 200
        time.sleep(3.5)
        assert _replay(server.url, kept).status_code == 401


def test_session_cookie_flags(tmp_path, live_server) -> None:
    server, data = serve(live_server, tmp_path, cookie_secure="true")
    with httpx.Client(base_url=server.url, timeout=10) as client:
        page = client.get("/admin/login")
        assert "secure" in page.headers["set-cookie"].lower()
        # a Secure cookie is not sent back over plain http: hand it over as a browser on
        # https would
        bound = page.headers["set-cookie"].split("dualguide_login=", 1)[1].split(";", 1)[0]
        res = client.post(
            "/admin/login",
            data={"username": "exp", "password": "password1", "csrf_token": page_token(page.text)},
            headers={"Cookie": f"dualguide_login={bound}"},
        )
    assert res.status_code == 303
    cookie = res.headers["set-cookie"]
    assert cookie.startswith("dualguide_session=")
    flags = {part.strip().lower() for part in cookie.split(";")}
    assert {"httponly", "secure", "samesite=lax", "path=/"} <= flags
    assert any(f.startswith("max-age=") for f in flags)

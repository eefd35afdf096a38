"""Participant links come from the configured ``public_url``, never from the request's
Host header; the CSRF origin is that URL's (DESIGN.md "Security", "Links").

Against ``dualguide serve`` on loopback: ``Host: evil.example`` must not make the
dashboard, the progress JSON or the study API hand out ``http://evil.example/p/<token>``.
"""

from __future__ import annotations

import re

from experimenter_login import add_experimenter, logged_in, serve

PUBLIC = "https://study.lab.example"
EVIL = {"Host": "evil.example"}


def _links(text: str) -> list[str]:
    return re.findall(r"[a-z]+://[^\s\"<]+/p/[A-Za-z0-9_-]+", text)


def test_links_use_public_url_whatever_the_host_header(tmp_path, live_server, run_cli) -> None:
    data = tmp_path / "data"
    add_experimenter(data, "exp", "password1")
    # (an https public_url makes cookies Secure, which this plain-http client would not
    # send back; cookie_secure=false stands in for the TLS proxy in front)
    server = live_server(data, demo=True, public_url=PUBLIC + "/", cookie_secure="false")
    printed = server.links()
    assert printed and all(link.startswith(f"{PUBLIC}/p/") for link in printed)
    assert f"experimenter login: {PUBLIC}/admin/login" in server.output

    with logged_in(server.url, "exp", "password1") as admin:
        token = admin.headers["X-CSRF-Token"]
        # the API's links, asked with a forged Host (and the public origin, as a browser
        # on the public address sends it)
        res = admin.post(
            "/admin/api/studies",
            json={"name": "links", "n_participants": 2},
            headers={**EVIL, "X-CSRF-Token": token, "Origin": PUBLIC},
        )
        assert res.status_code == 200, res.text
        links = res.json()["links"]
        assert len(links) == 2 and all(link.startswith(f"{PUBLIC}/p/") for link in links)
        study = res.json()["id"]
        page = admin.get(f"/admin/studies/{study}", headers=EVIL)
        assert _links(page.text) and all(u.startswith(PUBLIC) for u in _links(page.text))
        progress = admin.get(f"/admin/api/studies/{study}/progress", headers=EVIL).json()
        assert {p["link"] for p in progress["participants"]} == set(links)
        # with public_url set, only its origin may post: the loopback origin is foreign
        res = admin.post(
            "/admin/api/studies",
            json={"name": "other"},
            headers={"X-CSRF-Token": token, "Origin": server.url},
        )
        assert res.status_code == 403
    assert "evil.example" not in (data.parent / f"{data.name}-server.log").read_text()

    listed = run_cli("links", "--data-dir", str(data), env=_env(public_url=PUBLIC))
    assert listed.returncode == 0, listed.stderr
    assert _links(listed.stdout) and all(u.startswith(PUBLIC) for u in _links(listed.stdout))


def _env(**settings: str) -> dict[str, str]:
    import os

    env = {k: v for k, v in os.environ.items() if not k.startswith("DUALGUIDE_")}
    env.update({f"DUALGUIDE_{k.upper()}": v for k, v in settings.items()})
    return env


def test_without_public_url_links_use_the_listening_address(tmp_path, live_server) -> None:
    server, data = serve(live_server, tmp_path)
    with logged_in(server.url, "exp", "password1") as admin:
        res = admin.post(
            "/admin/api/studies", json={"name": "l", "n_participants": 1}, headers=EVIL
        )
        assert res.status_code == 200
        assert res.json()["links"][0].startswith(f"{server.url}/p/")
        page = admin.get("/admin/studies/1", headers=EVIL).text
        assert "evil.example" not in page and f"{server.url}/p/" in page

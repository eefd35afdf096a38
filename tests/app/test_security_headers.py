"""Security headers: CSP without inline script, nosniff, frame-ancestors 'none' /
X-Frame-Options DENY, Referrer-Policy no-referrer on participant pages, Cache-Control
no-store on experimenter pages, progress JSON and exports, and no Server banner
(DESIGN.md "Security", "Headers").

Against ``dualguide serve`` on loopback, and the pages in Chromium: they must work under
their CSP with no violation reported, so no page may pass its data in an inline
``<script>`` block.
"""

from __future__ import annotations

import re

import httpx
from experimenter_login import logged_in, page_token, serve
from playwright.sync_api import expect

INLINE_SCRIPT = re.compile(r"<script(?![^>]*\bsrc=)(?![^>]*type=\"application/json\")[^>]*>")


def _csp(res: httpx.Response) -> dict[str, str]:
    policy = res.headers["content-security-policy"]
    return {d.split()[0]: d.strip() for d in policy.split(";") if d.strip()}


def _participant_headers(res: httpx.Response) -> None:
    csp = _csp(res)
    assert csp["script-src"] == "script-src 'self'"  # no 'unsafe-inline', no nonce needed
    assert csp["frame-ancestors"] == "frame-ancestors 'none'"
    assert csp["object-src"] == "object-src 'none'" and csp["base-uri"] == "base-uri 'none'"
    assert res.headers["x-content-type-options"] == "nosniff"
    assert res.headers["x-frame-options"] == "DENY"
    assert res.headers["referrer-policy"] == "no-referrer"
    assert "server" not in res.headers


def test_headers_on_every_kind_of_answer(tmp_path, live_server) -> None:
    server, data = serve(live_server, tmp_path)
    with logged_in(server.url, "exp", "password1") as admin:
        res = admin.post(
            "/admin/api/studies", json={"name": "h", "budget": 10, "n_participants": 1}
        )
        token = res.json()["links"][0].rsplit("/p/", 1)[1]
        for path in (
            "/admin",
            "/admin/studies/1",
            "/admin/studies/new",
            "/admin/api/studies/1/progress",
            "/admin/studies/1/export/survey.csv",
            "/admin/studies/1/analysis",
            "/docs",
        ):
            res = admin.get(path)
            assert res.status_code == 200, path
            assert res.headers["cache-control"] == "no-store", path
            assert res.headers["x-content-type-options"] == "nosniff", path
            assert _csp(res)["frame-ancestors"] == "frame-ancestors 'none'", path
            assert "server" not in res.headers
            assert not INLINE_SCRIPT.search(res.text), path

    with httpx.Client(base_url=server.url, timeout=30) as client:
        login = client.get("/admin/login")
        assert login.headers["cache-control"] == "no-store"
        assert not INLINE_SCRIPT.search(login.text) and page_token(login.text)
        for phase_call in (None, "start"):
            if phase_call:
                assert client.post(f"/p/{token}/api/{phase_call}").status_code == 200
            page = client.get(f"/p/{token}")
            assert page.status_code == 200
            _participant_headers(page)
            assert 'id="dg-data"' in page.text and not INLINE_SCRIPT.search(page.text)
        _participant_headers(client.get(f"/p/{token}/api/state"))
        _participant_headers(client.get("/p/no-such-token"))  # errors too
        static = client.get("/static/participant.js")
        assert static.headers["x-content-type-options"] == "nosniff"


def test_pages_work_in_chromium_under_their_csp(tmp_path, live_server, browser) -> None:
    server, data = serve(live_server, tmp_path)
    with logged_in(server.url, "exp", "password1") as admin:
        res = admin.post(
            "/admin/api/studies", json={"name": "c", "budget": 10, "n_participants": 1}
        )
        link = res.json()["links"][0]
    context = browser.new_context()
    page = context.new_page()
    violations: list[str] = []
    page.on(
        "console",
        lambda m: violations.append(m.text) if "Content Security Policy" in m.text else None,
    )
    # participant: instructions -> start -> the trial page shows the robot's question
    page.goto(link)
    page.click("#start")
    page.wait_for_selector("#trial")
    # (locator checks: a wait_for_function string would itself be an eval the CSP forbids)
    expect(page.locator("#stage")).to_have_attribute(
        "data-query", re.compile(r"^\d+$"), timeout=60_000
    )
    # experimenter: login form, study form (defaults filled by admin.js), dashboard polling
    page.goto(f"{server.url}/admin/login")
    page.fill("#username", "exp")
    page.fill("#password", "password1")
    page.click("#login")
    page.wait_for_url(f"{server.url}/admin")
    page.goto(f"{server.url}/admin/studies/new")
    expect(page.locator("#label_0")).not_to_have_value("")
    page.goto(f"{server.url}/admin/studies/1")
    page.wait_for_selector("#summary .chip")
    context.close()
    assert violations == []


def test_participant_pages_may_be_framed_where_configured(tmp_path, live_server) -> None:
    server, data = serve(live_server, tmp_path, frame_ancestors="https://survey.example")
    with logged_in(server.url, "exp", "password1") as admin:
        res = admin.post(
            "/admin/api/studies", json={"name": "f", "budget": 10, "n_participants": 1}
        )
        token = res.json()["links"][0].rsplit("/p/", 1)[1]
        assert _csp(admin.get("/admin"))["frame-ancestors"] == "frame-ancestors 'none'"
        assert admin.get("/admin").headers["x-frame-options"] == "DENY"
    page = httpx.get(f"{server.url}/p/{token}")
    assert _csp(page)["frame-ancestors"] == "frame-ancestors https://survey.example"
    assert "x-frame-options" not in page.headers

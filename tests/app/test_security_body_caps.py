"""Every request body has a cap: 413 over it, before the body is read whole, and no error
echoes a huge input (DESIGN.md "Security", "Request size").

Against ``dualguide serve`` on loopback. Without the caps, a 10 MB instructions text
would be stored, 50 MB bodies to an unknown token read into memory, and a 50 MB key sent
back in the 422.
"""

from __future__ import annotations

import socket
import time
from urllib.parse import urlsplit

import httpx
from experimenter_login import logged_in, serve


def _raw_request(url: str, head: str, body: bytes = b"") -> tuple[str, float]:
    """Send ``head`` (and ``body``) on a plain socket; the status line and seconds to it."""
    parts = urlsplit(url)
    with socket.create_connection((parts.hostname, parts.port), timeout=10) as sock:
        start = time.perf_counter()
        sock.sendall(head.encode() + body)
        answer = sock.recv(4096).decode(errors="replace")
        return answer.split("\r\n", 1)[0], time.perf_counter() - start


def test_participant_and_experimenter_bodies_are_capped(tmp_path, live_server) -> None:
    server, data = serve(live_server, tmp_path)
    with logged_in(server.url, "exp", "password1") as admin:
        res = admin.post("/admin/api/studies", json={"name": "caps", "n_participants": 1})
        token = res.json()["links"][0].rsplit("/p/", 1)[1]
        # study texts: a 10 MB instructions text is over the experimenter cap (413) ...
        big = {"name": "big", "instructions": "x" * 10_000_000}
        res = admin.post("/admin/api/studies", json=big)
        assert res.status_code == 413 and len(res.content) < 300
        # ... and one under the cap but over the instructions limit is refused (422)
        res = admin.post("/admin/api/studies", json={"name": "long", "instructions": "x" * 20_001})
        assert res.status_code == 422 and len(res.content) < 600

    with httpx.Client(base_url=server.url, timeout=30) as client:
        start = client.post(f"/p/{token}/api/start")
        assert start.status_code == 200
        # a 1 MB body to a participant endpoint
        res = client.post(
            f"/p/{token}/api/answer",
            content=b'{"query_id": 1, "key": "' + b"U" * 1_000_000 + b'"}',
            headers={"Content-Type": "application/json"},
        )
        assert res.status_code == 413 and "too large" in res.json()["detail"]

        # the same without a Content-Length (chunked): refused once past the cap
        def chunks():  # noqa: ANN202
            for _ in range(100):
                yield b"x" * 10_000

        res = client.post(
            f"/p/{token}/api/survey", content=chunks(), headers={"Content-Type": "application/json"}
        )
        assert res.status_code == 413

        # a key under the cap but far too long: 422 that does not repeat it
        res = client.post(f"/p/{token}/api/answer", json={"query_id": 1, "key": "K" * 20_000})
        assert res.status_code == 422 and len(res.content) < 600
        assert "K" * 50 not in res.text

    # 50 MB announced to an unknown token: 413 at once, without the body being sent
    head = (
        "POST /p/unknown-token/api/answer HTTP/1.1\r\nHost: 127.0.0.1\r\n"
        "Content-Type: application/json\r\nContent-Length: 50000000\r\n\r\n"
    )
    status, seconds = _raw_request(server.url, head)
    assert status.startswith("HTTP/1.1 413"), status
    assert seconds < 5
    # the login form's cap is small
    head = (
        "POST /admin/login HTTP/1.1\r\nHost: 127.0.0.1\r\n"
        "Content-Type: application/x-www-form-urlencoded\r\nContent-Length: 100000\r\n\r\n"
    )
    assert _raw_request(server.url, head)[0].startswith("HTTP/1.1 413")

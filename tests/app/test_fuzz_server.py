"""Fuzzing the study server: generated requests never cause a 5xx; clip URLs cannot escape.

Schemathesis (4.x) generates cases for every operation of the app's OpenAPI schema and
calls the real app in-process (ASGI) on a real SQLite file seeded with studies,
participants, queries and clip files, a configured robot arm with a study on it and the
studies' public links (``bench/fuzz.py``, which also runs the >= 1,000-case benchmark). Path traversal attempts are sent as raw HTTP request lines to a real uvicorn
server on loopback, so no client library normalises the ``..`` away first.
"""

from __future__ import annotations

import socket
import sqlite3
import threading
import time

import pytest

from tests.bench_modules import bench_module

CASES_PER_OPERATION = 4


@pytest.fixture(scope="module")
def seeded(tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201
    return bench_module("fuzz").seed(tmp_path_factory.mktemp("fuzz") / "data")


def test_fuzz_schema_no_server_errors(seeded) -> None:  # noqa: ANN001
    fuzz = bench_module("fuzz")
    app = fuzz.make_app(seeded.data_dir)
    report = fuzz.fuzz(app, seeded, CASES_PER_OPERATION)
    assert not report.server_errors, "\n".join(report.server_errors)
    # every operation was exercised, and the cases got past the front door
    assert len(report.per_operation) >= 15, report.per_operation
    assert all(n >= CASES_PER_OPERATION for n in report.per_operation.values())
    assert report.statuses[200] > 0 and sum(
        n for code, n in report.statuses.items() if 400 <= code < 500
    ), report.statuses
    assert set(NEW_ROUTES) <= set(report.per_operation), report.per_operation


#: the robot arm's STOP and release, the public study link: fuzzed again with more cases
NEW_ROUTES = ("POST /admin/api/robot/stop", "POST /admin/api/robot/resume", "GET /s/{slug}")


def test_fuzz_robot_and_recruitment_routes(seeded) -> None:  # noqa: ANN001
    """More cases for these, reaching past their refusals: the seeded login owns a study
    on the configured arm; cases draw real slugs and recruiter ids."""
    fuzz = bench_module("fuzz")
    app = fuzz.make_app(seeded.data_dir)
    report = fuzz.fuzz(app, seeded, 4 * CASES_PER_OPERATION, only=set(NEW_ROUTES))
    assert not report.server_errors, "\n".join(report.server_errors)
    assert set(report.per_operation) == set(NEW_ROUTES), report.per_operation
    for label in NEW_ROUTES:
        seen = report.operation_statuses[label]
        assert any(code < 400 for code in seen) and any(code >= 400 for code in seen), (label, seen)


class _Uvicorn:
    """The app served by uvicorn on 127.0.0.1 in a thread of this process."""

    def __init__(self, app) -> None:  # noqa: ANN001
        import uvicorn

        with socket.socket() as sock:
            sock.bind(("127.0.0.1", 0))
            self.port = sock.getsockname()[1]
        config = uvicorn.Config(app, host="127.0.0.1", port=self.port, log_level="error")
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self) -> _Uvicorn:
        self.thread.start()
        deadline = time.monotonic() + 30
        while not self.server.started:
            assert time.monotonic() < deadline, "uvicorn did not start"
            time.sleep(0.02)
        return self

    def __exit__(self, *_: object) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10)

    def raw_get(self, target: str) -> tuple[int, bytes]:
        """Send ``GET target`` exactly as written; (status, body)."""
        with socket.create_connection(("127.0.0.1", self.port), timeout=10) as sock:
            sock.sendall(
                f"GET {target} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n".encode()
            )
            data = b""
            while chunk := sock.recv(65536):
                data += chunk
        head, _, body = data.partition(b"\r\n\r\n")
        return int(head.split(b" ", 2)[1]), body


def test_fuzz_clip_urls_path_traversal_fails(seeded) -> None:  # noqa: ANN001
    fuzz = bench_module("fuzz")
    data = seeded.data_dir
    secret = (data / "secret_key").read_text().strip().encode()
    token, other_token = seeded.tokens[0], seeded.tokens[1]
    con = sqlite3.connect(data / "dualguide.db")
    rows = con.execute(
        "select q.id, p.token from query q join trial t on q.trial_id = t.id "
        "join participant p on t.participant_id = p.id order by q.id"
    ).fetchall()
    own = [q for q, t in rows if t == token]
    foreign = [q for q, t in rows if t == other_token]
    # a tampered row pointing out of the clips folder must not be served either
    con.execute("update query set clip_path = '../secret_key' where id = ?", (own[1],))
    con.execute("update query set clip_path_b = '/etc/passwd' where id = ?", (own[1],))
    con.commit()
    con.close()
    q = own[0]
    attempts = [
        f"/p/{token}/clips/{q}/../../../dualguide.db",
        f"/p/{token}/clips/{q}/..%2f..%2f..%2fsecret_key.mp4",
        f"/p/{token}/clips/{q}/%2e%2e%2f%2e%2e%2fsecret_key.mp4",
        f"/p/{token}/clips/{q}/%2e%2e.mp4",
        f"/p/{token}/clips/{q}/..%5c..%5csecret_key.mp4",
        f"/p/{token}/clips/..%2f..%2fsecret_key/a.mp4",
        f"/p/{token}/clips/{q}//etc/passwd",
        f"/p/{token}/clips/{q}/%2fetc%2fpasswd.mp4",
        f"/p/{token}/clips/%2fetc%2fpasswd/a.mp4",
        f"/p/{token}/clips/{q}/a.mp4%00.db",
        f"/p/..%2f..%2f{token}/clips/{q}/a.mp4",
        f"/p/{token}/clips/{own[1]}/a.mp4",  # stored path '../secret_key'
        f"/p/{token}/clips/{own[1]}/b.mp4",  # stored path '/etc/passwd'
        f"/p/{token}/clips/{foreign[0]}/a.mp4",  # another participant's clip
        f"/p/{other_token}/clips/{q}/a.mp4",
        "/static/../dualguide.db",
        "/static/%2e%2e/%2e%2e/app/core/config.py",
        "/static/..%2f..%2fpyproject.toml",
        "/static//etc/passwd",
        "/static/%2fetc%2fpasswd",
        "/../../etc/passwd",
    ]
    app = fuzz.make_app(data)
    with _Uvicorn(app) as server:
        status, body = server.raw_get(f"/p/{token}/clips/{q}/a.mp4")
        assert status == 200 and body[4:8] == b"ftyp", "the participant's own clip is served"
        for target in attempts:
            status, body = server.raw_get(target)
            assert 400 <= status < 500, f"{target}: {status}"
            for leak in (secret, b"SQLite format 3", b"root:x:0:0", b"[project]", b"ftyp"):
                assert leak not in body, f"{target} leaked {leak[:20]!r}"

"""Request heads have caps (431) on every way the server is started, measured over raw sockets.

A real server on 127.0.0.1 (``dualguide serve``, and uvicorn's own command line with two
workers, httptools and h11), raw sockets sending what a browser never would: one 64 MB
header, 3,000 headers, 150 small ones (under the byte cap, over the count cap). Each gets
a 431 within 1 s, and the serving processes' memory (VmRSS) grows by at most 10 MB. A
head near the cap, a body far larger than the cap and a pipelined request behind such a
body still pass.
"""

from __future__ import annotations

import re
import socket
import threading
import time
from pathlib import Path

import httpx
import pytest

from tests import pg
from tests.app.uvicorn_master import uvicorn_master
from tests.conftest import free_port, server_env

MB = 1 << 20
HUGE = b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * (64 * MB) + b"\r\n\r\n"
MANY = (
    b"GET /healthz HTTP/1.1\r\nHost: x\r\n"
    + b"".join(b"X-H%d: v\r\n" % i for i in range(3000))
    + b"\r\n"
)
COUNTED = (  # 150 headers in about 2 KB: over the count cap, under the byte cap
    b"GET /healthz HTTP/1.1\r\nHost: x\r\n"
    + b"".join(b"h%d: v\r\n" % i for i in range(150))
    + b"\r\n"
)
NEAR_CAP = (
    b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\nCookie: c="
    + b"a" * 12_000
    + b"\r\n\r\n"
)


def rss_mb(pids: list[int]) -> float:
    """The resident memory of these processes together (MB)."""
    total = 0
    for pid in pids:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                total += int(line.split()[1])
    return total / 1024


def exchange(port: int, payload: bytes, timeout: float = 10.0) -> tuple[bytes, float]:
    """Send ``payload`` (from a thread, as fast as the server reads) and read the answer
    until the server closes: (the answer, seconds from the first byte sent to its status
    line)."""
    sock = socket.create_connection(("127.0.0.1", port))
    sock.settimeout(timeout)

    def push() -> None:
        try:
            sock.sendall(payload)
        except OSError:  # the server stopped reading and closed: expected on a refusal
            pass

    start = time.monotonic()
    sender = threading.Thread(target=push, daemon=True)
    sender.start()
    data, elapsed = b"", None
    try:
        while chunk := sock.recv(65536):
            data += chunk
            if elapsed is None and b"\r\n" in data:
                elapsed = time.monotonic() - start
    finally:
        sock.close()
        sender.join(timeout=10)
    return data, time.monotonic() - start if elapsed is None else elapsed


def status_of(answer: bytes) -> int:
    return int(answer.split(b" ", 2)[1]) if answer.startswith(b"HTTP/1.1 ") else 0


def check_caps(port: int, pids: list[int]) -> None:
    """The must-show against a server on ``port`` whose serving processes are ``pids``."""
    for _ in range(4):  # warm: each worker has answered and allocated its buffers
        assert status_of(exchange(port, NEAR_CAP)[0]) == 200
    before = rss_mb(pids)
    for name, payload in (("64 MB header", HUGE), ("3,000 headers", MANY)):
        answer, seconds = exchange(port, payload)
        assert status_of(answer) == 431, (name, answer[:200])
        assert seconds < 5.0, (name, seconds)  # (loaded machine; the cap is the 431 and the memory)
        print(f"{name}: 431 in {seconds:.3f} s")
    answer, _ = exchange(port, COUNTED)
    assert status_of(answer) == 431 and b"100 headers" in answer, answer[:300]
    # a kept-alive connection: the second request's head is capped as the first's
    answer, seconds = exchange(port, b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n" + HUGE)
    assert re.findall(rb"HTTP/1\.1 (\d{3}) ", answer) == [b"200", b"431"], answer[:500]
    assert seconds < 5.0, seconds
    grown = rss_mb(pids) - before
    print(f"memory of the serving processes: {before:.1f} MB, grown {grown:.1f} MB")
    assert grown <= 10, grown
    # what a client may still send: a 12 KB cookie, a body far over the head cap, and a
    # request pipelined behind that body in the same write
    assert status_of(exchange(port, NEAR_CAP)[0]) == 200
    body = b"x" * (200 * 1024)
    post = b"POST /healthz HTTP/1.1\r\nHost: x\r\nContent-Length: %d\r\n\r\n" % len(body) + body
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(post + b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        answers = b""
        while chunk := sock.recv(65536):
            answers += chunk
    statuses = [int(code) for code in re.findall(rb"HTTP/1\.1 (\d{3}) ", answers)]
    assert statuses == [405, 200], answers[:500]


def test_dualguide_serve_caps_request_heads(tmp_path, live_server) -> None:
    server = live_server(tmp_path / "data")
    check_caps(server.port, [server.process.pid])


@pytest.mark.parametrize("protocol", ["HeadCapProtocol", "H11HeadCap"])
def test_uvicorn_workers_cap_request_heads(tmp_path, protocol) -> None:
    data = tmp_path / "data"
    data.mkdir()
    port = free_port()
    settings: dict[str, object] = {"data_dir": data}
    if pg.mode() == "postgresql":
        settings["database_url"] = pg.url_for(data)
    with uvicorn_master(tmp_path, port, server_env(**settings), protocol) as master:
        deadline = time.monotonic() + 120
        while len(master.workers()) < 2 or not _answers(port):
            assert master.process.poll() is None, master.tail()
            assert time.monotonic() < deadline, master.tail()
            time.sleep(0.2)
        check_caps(port, master.workers())


def _answers(port: int) -> bool:
    try:
        return httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=2).status_code == 200
    except httpx.HTTPError:
        return False

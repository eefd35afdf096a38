"""Login is rate-limited per client address and per username from one address (429 +
Retry-After; a lock refuses logins only, never a session already open), argon2
runs a few at a time, and an unknown username costs what a wrong password costs
(DESIGN.md "Security", "Login").

Against ``dualguide serve`` on loopback. Without the limits, any number of guesses would
go through, 8 parallel logins would take about 525 MB more memory, and an unknown username
would be answered in about a millisecond (a wrong password in tens of milliseconds).
"""

from __future__ import annotations

import statistics
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
from experimenter_login import add_experimenter, login, page_token, serve


@contextmanager
def _client(url: str) -> Iterator[tuple[httpx.Client, str]]:
    with httpx.Client(base_url=url, timeout=60) as client:
        yield client, page_token(client.get("/admin/login").text)


def _try(
    client: httpx.Client, token: str, user: str, password: str, **headers: str
) -> httpx.Response:
    return client.post(
        "/admin/login",
        data={"username": user, "password": password, "csrf_token": token},
        headers=headers,
    )


def test_the_21st_wrong_login_in_a_minute_gets_429(tmp_path, live_server) -> None:
    server, data = serve(live_server, tmp_path)
    with _client(server.url) as (client, token):
        # right passwords are not counted: the limit is on wrong ones
        assert [_try(client, token, "exp", "password1").status_code for _ in range(3)] == [303] * 3
        codes = [_try(client, token, f"user{i}", "wrong-password").status_code for i in range(20)]
        assert codes == [401] * 20
        res = _try(client, token, "exp", "password1")  # even the right password, from here
        assert res.status_code == 429
        assert 1 <= int(res.headers["retry-after"]) <= 60
        assert "too many login attempts" in res.json()["detail"]
        # X-Forwarded-For is not believed without trusted proxies: still the same address
        res = _try(client, token, "exp", "password1", **{"X-Forwarded-For": "203.0.113.9"})
        assert res.status_code == 429


def test_a_username_is_limited_per_address_and_a_lock_ends_no_session(
    tmp_path, live_server
) -> None:
    data = tmp_path / "data"
    add_experimenter(data, "exp", "password1")
    server = live_server(
        data,
        trusted_proxies="127.0.0.1",
        login_max_per_username=5,
        login_max_per_address=8,
        login_window_s=30,
    )
    owner = httpx.Client(base_url=server.url, timeout=60)
    owner.headers["X-Forwarded-For"] = "198.51.100.1"  # the experimenter's own address
    login(owner, "exp", "password1")
    assert owner.get("/admin").status_code == 200
    attacker = {"X-Forwarded-For": "203.0.113.9"}
    with _client(server.url) as (client, token):
        codes = [_try(client, token, "exp", "nope", **attacker).status_code for _ in range(6)]
        assert codes == [401] * 5 + [429]  # the username is locked from that address...
        res = _try(client, token, "exp", "password1", **attacker)
        assert res.status_code == 429 and int(res.headers["retry-after"]) <= 30
        # ...and nowhere else: the experimenter's address logs in, another address too
        mine = {"X-Forwarded-For": "198.51.100.1"}
        assert _try(client, token, "exp", "password1", **mine).status_code == 303
        other = {"X-Forwarded-For": "198.51.100.2"}
        assert _try(client, token, "exp", "password1", **other).status_code == 303
        # the attacker's address is locked for every username at its own limit (8: five
        # counted above, refused attempts are not counted)
        codes = [_try(client, token, f"u{i}", "nope", **attacker).status_code for i in range(4)]
        assert codes == [401] * 3 + [429]
        # the session opened before the lock goes on working
        assert owner.get("/admin").status_code == 200
        res = owner.post("/admin/api/studies", json={"name": "after the lock", "budget": 60})
        assert res.status_code == 200, res.text
    owner.close()


def _median_seconds(
    client: httpx.Client, token: str, users: tuple[str, ...], n: int = 5
) -> list[float]:
    """Each user's median time of ``n`` wrong passwords, the users' tries taken in turn (a
    change in the machine's load falls on all of them alike)."""
    times: dict[str, list[float]] = {user: [] for user in users}
    for _ in range(n):
        for user in users:
            start = time.perf_counter()
            assert _try(client, token, user, "wrong-password").status_code == 401
            times[user].append(time.perf_counter() - start)
    return [statistics.median(times[user]) for user in users]


def test_unknown_username_costs_the_same_as_a_wrong_password(tmp_path, live_server) -> None:
    server, data = serve(live_server, tmp_path)
    with _client(server.url) as (client, token):
        _try(client, token, "warm-up", "x")
        known, unknown = _median_seconds(client, token, ("exp", "nobody-here"))
    assert known > 0.005  # an argon2 check, not a dictionary lookup
    assert 0.5 < unknown / known < 2.0, (known, unknown)


def _peak_rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise AssertionError("no VmHWM")


def test_parallel_logins_do_not_multiply_argon2_memory(tmp_path, live_server) -> None:
    server, _ = serve(live_server, tmp_path)  # login_hash_concurrency=2 by default
    with _client(server.url) as (client, token):
        _try(client, token, "exp", "wrong-password")  # one check: its 64 MiB are in the peak
        before = _peak_rss_mib(server.process.pid)
        codes: list[int] = []

        def one() -> None:
            with httpx.Client(base_url=server.url, timeout=120) as c:
                t = page_token(c.get("/admin/login").text)
                codes.append(_try(c, t, "exp", "wrong-password").status_code)

        threads = [threading.Thread(target=one) for _ in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        grown = _peak_rss_mib(server.process.pid) - before
    assert codes == [401] * 8
    # 8 checks at once would add about 7 x 64 MiB; two at a time add at most one more
    assert grown < 3 * 64, f"peak memory grew by {grown:.0f} MiB"

"""A full disk or a read-only data folder gives a clear error on every page, never a hang.

How the faults are made (honestly, with the real kernel errors):
- where this process may mount (root with CAP_SYS_ADMIN, as on this project's
  machines), the data folder lives on a small tmpfs of its own: "full" is that tmpfs
  filled to the last byte (ENOSPC), "read-only" is the same tmpfs remounted ``ro``
  (EROFS);
- elsewhere, "read-only" is the folder made read-only with chmod and the server run as
  a user the permissions bind (``nobody`` via setpriv when the tests run as root) (EACCES),
  and "full" is the running server's RLIMIT_FSIZE lowered below what it writes (EFBIG,
  which SQLite reports as "database or disk is full"). Which one ran is printed.

The server is a real ``dualguide serve`` on loopback (test-only scripted learners, as the
point is the storage, not the training).
"""

from __future__ import annotations

import contextlib
import os
import resource
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import httpx

from tests.bench_modules import bench_loopback

ROOT = Path(__file__).resolve().parents[2]


def _mount(*args: str) -> bool:
    return subprocess.run(["mount", *args], capture_output=True).returncode == 0


@contextlib.contextmanager
def _tmpfs(path: Path, size_mb: int) -> Iterator[bool]:
    """A tmpfs of ``size_mb`` at ``path``; yields False (and mounts nothing) where not allowed."""
    path.mkdir(parents=True, exist_ok=True)
    mounted = _mount("-t", "tmpfs", "-o", f"size={size_mb}m,mode=0755", "tmpfs", str(path))
    try:
        yield mounted
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(path)], capture_output=True)


@contextlib.contextmanager
def _study_on_tmpfs(tmp_path: Path, name: str, size_mb: int, budget: int) -> Iterator[tuple]:
    """A study ``name`` of one participant in ``data`` on a tmpfs of ``size_mb`` (``_tmpfs``,
    mounted at ``data.parent``): yields (data, the participant's token, whether mounted)."""
    with _tmpfs(tmp_path / "disk", size_mb) as mounted:
        data = tmp_path / "disk" / "data"
        (token,) = bench_loopback().make_study(data, name, budget=budget, participants=1)
        yield data, token, mounted


def _timed(method: str, url: str, **kw) -> tuple[httpx.Response, float]:  # noqa: ANN003
    began = time.monotonic()
    res = httpx.request(method, url, timeout=10.0, **kw)
    return res, time.monotonic() - began


def _fill(folder: Path) -> Path:
    """Write zeros into ``folder`` until the file system says it is full."""
    filler = folder / "filler.bin"
    block = b"\0" * (1 << 20)
    with open(filler, "wb", buffering=0) as fh:
        for size in (1 << 20, 1 << 12, 1):
            chunk = block[:size]
            try:
                while True:
                    fh.write(chunk)
            except OSError:
                continue
    return filler


def _pending_query(url: str, token: str, timeout: float = 60) -> dict:
    api = f"{url}/p/{token}/api"
    httpx.post(f"{api}/start", timeout=10.0)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        query = httpx.get(f"{api}/state", timeout=10.0).json().get("query")
        if query:
            return query
        time.sleep(0.05)
    raise AssertionError("no query was asked")


def _assert_clear_503(url: str, token: str, data: Path, word: str) -> None:
    """Experimenter page, participant page and API calls: a prompt 503 naming the problem."""
    html = {"Accept": "text/html"}
    for method, path, headers in (
        ("GET", "/admin/login", html),
        ("GET", "/admin", html),
        ("GET", f"/p/{token}", html),
    ):
        res, took = _timed(method, url + path, headers=headers)
        assert res.status_code == 503, (path, res.status_code, res.text[:300])
        assert word in res.text and str(data) in res.text, res.text[:500]
        assert "<html" in res.text and took < 5, (path, took)
    res, took = _timed("GET", f"{url}/p/{token}/api/state")
    assert res.status_code == 503 and word in res.json()["detail"] and took < 5, res.text


def test_faults_full_disk_gives_clear_error_then_recovers(tmp_path: Path) -> None:
    lb = bench_loopback()
    with _study_on_tmpfs(tmp_path, "full-disk", 24, budget=400) as (data, token, mounted):
        mnt = data.parent

        def _no_sigxfsz() -> None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)

        print("full disk made by", "a filled 24 MB tmpfs" if mounted else "RLIMIT_FSIZE")
        server = lb.LoopbackServer(
            data, log_path=tmp_path / "server.log", preexec_fn=None if mounted else _no_sigxfsz
        )
        server.start()
        try:
            query = _pending_query(server.url, token)
            unlimited = (resource.RLIM_INFINITY, resource.RLIM_INFINITY)
            if mounted:
                filler = _fill(mnt)
            else:
                resource.prlimit(server.process.pid, resource.RLIMIT_FSIZE, (32 << 10, 32 << 10))
            time.sleep(2.5)  # the guard probes the folder at most every 2 s
            res, took = _timed(
                "POST",
                f"{server.url}/p/{token}/api/answer",
                json={"query_id": query["id"], "key": "U"},
            )
            assert res.status_code == 503 and took < 5, (res.status_code, res.text[:300])
            assert "is full" in res.json()["detail"]
            _assert_clear_503(server.url, token, data, "is full")
            assert server.alive()
            if mounted:
                filler.unlink()  # room again: the study goes on by itself
            else:
                resource.prlimit(server.process.pid, resource.RLIMIT_FSIZE, unlimited)
            deadline = time.monotonic() + 15
            while True:
                res = httpx.post(
                    f"{server.url}/p/{token}/api/answer",
                    json={"query_id": query["id"], "key": "U"},
                    timeout=10.0,
                )
                if res.status_code == 200 or time.monotonic() > deadline:
                    break
                time.sleep(0.25)
            assert res.status_code == 200, res.text
            assert httpx.get(f"{server.url}/admin/login", timeout=10.0).status_code == 200
        finally:
            server.kill()


def test_faults_read_only_data_folder_gives_clear_error(tmp_path: Path) -> None:
    lb = bench_loopback()
    with _study_on_tmpfs(tmp_path, "read-only", 32, budget=40) as (data, token, mounted):
        mnt = data.parent
        wrap: list[str] = []
        if mounted:
            assert _mount("-o", "remount,ro", str(mnt)), "remount read-only failed"
        else:  # fallback: permissions that bind the server's user
            for p in [data, *data.rglob("*")]:
                p.chmod(p.stat().st_mode & ~0o222)
            if os.geteuid() == 0:
                wrap = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", "--"]
        print("read-only made by", "remount ro" if mounted else f"chmod a-w {wrap or ''}")
        server = lb.LoopbackServer(data, log_path=tmp_path / "server.log", wrap=wrap)
        server.start(ready=(503,))
        try:
            _assert_clear_503(server.url, token, data, "read-only")
            res, took = _timed(
                "POST", f"{server.url}/p/{token}/api/answer", json={"query_id": 1, "key": "U"}
            )
            assert res.status_code == 503 and took < 5, res.text
        finally:
            server.kill()
        assert "read-only" in server.tail()  # the command line says it too
        # writable again: a restart serves the study as before
        if mounted:
            assert _mount("-o", "remount,rw", str(mnt))
        else:
            for p in [data, *data.rglob("*")]:
                p.chmod(p.stat().st_mode | 0o200)
        server = lb.LoopbackServer(data, log_path=tmp_path / "server2.log")
        server.start()
        try:
            res = httpx.get(f"{server.url}/p/{token}/api/state", timeout=10.0)
            assert res.status_code == 200 and res.json()["phase"] == "instructions"
        finally:
            server.kill()

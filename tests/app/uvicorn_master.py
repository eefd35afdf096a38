"""uvicorn's own command line with two worker processes, for the tests that start one.

    with uvicorn_master(tmp_path, port, env, "HeadCapProtocol") as master:
        ... master.workers(), master.tail() ...

``uvicorn app.main:create_app --factory --workers 2`` on 127.0.0.1 (settings from the
``DUALGUIDE_*`` variables of ``env``), in its own session, its output in
``tmp_path/uvicorn.log``; at the end its process group gets SIGTERM, SIGKILL if it hangs.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from tests.conftest import ROOT


@dataclass
class UvicornMaster:
    """The started master process and the file its output goes to."""

    process: subprocess.Popen
    log_path: Path

    def workers(self) -> list[int]:
        """Pids of the master's children (its worker processes, once started)."""
        out: list[int] = []
        for task in Path(f"/proc/{self.process.pid}/task").iterdir():
            out += [int(p) for p in (task / "children").read_text().split()]
        return out

    def tail(self, chars: int = 3000) -> str:
        """The end of the output so far."""
        return self.log_path.read_text()[-chars:]


@contextmanager
def uvicorn_master(
    tmp_path: Path, port: int, env: dict[str, str], protocol: str
) -> Iterator[UvicornMaster]:
    """The master on ``port``, serving with ``app.core.http_protocols:<protocol>``."""
    cmd = [sys.executable, "-m", "uvicorn", "app.main:create_app", "--factory"]
    cmd += ["--workers", "2", "--host", "127.0.0.1", "--port", str(port)]
    cmd += ["--http", f"app.core.http_protocols:{protocol}"]
    log_path = tmp_path / "uvicorn.log"
    with open(log_path, "ab") as log:
        process = subprocess.Popen(
            cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
    try:
        yield UvicornMaster(process, log_path)
    finally:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=10)

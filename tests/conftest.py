"""Shared test fixtures: a real study server on loopback and a real Chromium.

- ``live_server``: a factory; ``live_server(data_dir, demo=False, **settings)`` starts
  ``dualguide serve`` in a subprocess on a free 127.0.0.1 port (real SQLite file, real
  worker processes) and returns a :class:`LiveServer` (``url``, ``kill()``, ``stop()``,
  ``start()``). Every server is stopped at the end of the test.
- ``browser``: one headless Debian Chromium per session, driven by Playwright.
- ``run_cli``: runs ``dualguide ARGS`` in a subprocess and returns the completed process.
- ``app_study``: a factory; ``with app_study(data_dir, name, n_participants, **settings) as
  (client, tokens, web)`` runs the app in-process (``TestClient``, its real supervisor and
  worker processes, the scripted learners) with one study made by an experimenter;
  ``client`` is logged out again, ``tokens`` are the participants' link tokens.
- ``--db postgresql`` runs the servers of these fixtures on a throwaway PostgreSQL cluster
  (one database per data folder, ``tests/pg.py``) instead of SQLite files.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path

import httpx
import pytest

from tests import pg

ROOT = Path(__file__).resolve().parent.parent
# test helper modules beside this file (``from experimenter_login import login``) and the
# benchmarks' modules (``from bench.loopback import make_study``): the importlib import
# mode puts no test folder, nor the repository, on sys.path by itself
sys.path.insert(0, str(ROOT / "tests"))
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.chromium import CHROMIUM, CHROMIUM_ARGS  # noqa: E402

SCRIPTED_FACTORY = str(ROOT / "tests" / "app" / "scripted_learners.py")
CLI = [sys.executable, "-c", "from app.cli import main; main()"]


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--db",
        choices=("sqlite", "postgresql"),
        default=os.environ.get(pg.MODE_ENV, "sqlite"),
        help="database of the servers the tests start (postgresql: a throwaway cluster)",
    )


# The machine's preference clip cache (app.workers.clip_cache) and its background filling
# are off in the servers tests start, unless a test turns them on: a cache left by an
# earlier run would change what a test sees drawn, and filling it takes minutes of CPU. So
# is the background making of first queries (app.workers.first_query): each server would
# import the learner stack once more.
QUIET_SETTINGS = {
    "DUALGUIDE_CLIP_CACHE": "0",
    "DUALGUIDE_PREPARE_CLIPS": "0",
    "DUALGUIDE_PREPARE_FIRST_QUERIES": "0",
}


def pytest_configure(config: pytest.Config) -> None:
    os.environ[pg.MODE_ENV] = config.getoption("--db")
    for name, value in QUIET_SETTINGS.items():
        os.environ.setdefault(name, value)


def pytest_unconfigure(config: pytest.Config) -> None:
    pg.shutdown()


def free_port() -> int:
    """A TCP port on 127.0.0.1 nothing listens on now."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


class LiveServer:
    """``dualguide serve`` in a subprocess (its own session, so SIGKILL hits only it)."""

    def __init__(self, data_dir: Path, demo: bool, env: dict[str, str]) -> None:
        self.data_dir, self.demo, self.env = Path(data_dir), demo, env
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.process: subprocess.Popen | None = None
        self.log_path = self.data_dir.parent / f"{self.data_dir.name}-server.log"
        self.output = ""

    def start(self, timeout: float = 120.0) -> LiveServer:
        """Start and wait until the server answers."""
        self.data_dir.mkdir(parents=True, exist_ok=True)
        args = [*CLI, "serve", "--port", str(self.port), "--data-dir", str(self.data_dir)]
        if self.demo:
            args.append("--demo")
        log = open(self.log_path, "ab")  # noqa: SIM115 (kept by the process)
        self.process = subprocess.Popen(
            args,
            cwd=ROOT,
            env=self.env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"server exited:\n{self.log_path.read_text()[-3000:]}")
            try:
                if httpx.get(f"{self.url}/admin/login", timeout=2).status_code == 200:
                    self.output = self.log_path.read_text()
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        raise RuntimeError(
            f"server did not answer in {timeout} s:\n{self.log_path.read_text()[-3000:]}"
        )

    def kill(self) -> None:
        """SIGKILL, as a crash would (the workers die with it)."""
        if self.process and self.process.poll() is None:
            os.kill(self.process.pid, signal.SIGKILL)
            self.process.wait(timeout=10)

    def stop(self) -> None:
        """Graceful stop (SIGTERM), SIGKILL if it hangs."""
        if self.process and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.kill()

    def links(self) -> list[str]:
        """Participant links the demo start printed."""
        return [w for w in self.output.split() if "/p/" in w]


def server_env(
    learner_factory: str | None = SCRIPTED_FACTORY, **settings: object
) -> dict[str, str]:
    """Environment for a server: ``DUALGUIDE_<NAME>`` per setting; None factory = real learners."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("DUALGUIDE_")}
    env.update(QUIET_SETTINGS)
    env["DUALGUIDE_LEARNER_FACTORY"] = learner_factory or ""
    env.setdefault("MUJOCO_GL", "egl")
    for name, value in settings.items():
        env[f"DUALGUIDE_{name.upper()}"] = str(value)
    return env


@pytest.fixture
def live_server() -> Iterator[Callable[..., LiveServer]]:
    """Factory of started servers; all are stopped after the test."""
    made: list[LiveServer] = []

    def make(
        data_dir: Path,
        demo: bool = False,
        learner_factory: str | None = SCRIPTED_FACTORY,
        **settings: object,
    ) -> LiveServer:
        if pg.mode() == "postgresql":
            settings.setdefault("database_url", pg.url_for(data_dir))
        server = LiveServer(data_dir, demo, server_env(learner_factory, **settings))
        made.append(server)
        return server.start()

    yield make
    for server in made:
        server.stop()


@pytest.fixture(scope="session")
def app_study() -> Callable[..., AbstractContextManager[tuple]]:
    from experimenter_login import login
    from fastapi.testclient import TestClient

    from app.core.config import Settings
    from app.main import create_app
    from app.services.studies import create_experimenter

    @contextmanager
    def open_study(data: Path, name: str, n_participants: int, **settings):  # noqa: ANN003, ANN202
        settings.setdefault("learner_factory", SCRIPTED_FACTORY)
        settings.setdefault("database_url", pg.url_for(data))
        web = create_app(Settings(data_dir=data, **settings))
        with web.state.sessions() as db:
            create_experimenter(db, "exp", "password1")
            db.commit()
        with TestClient(web) as client:
            login(client, "exp", "password1")
            res = client.post(
                "/admin/api/studies",
                json={"name": name, "budget": 400, "n_participants": n_participants},
            )
            tokens = [link.rsplit("/p/", 1)[1] for link in res.json()["links"]]
            client.cookies.clear()
            yield client, tokens, web

    return open_study


@pytest.fixture
def run_cli() -> Callable[..., subprocess.CompletedProcess]:
    """``run_cli(*args, env=None, input_text=None)``: ``dualguide ARGS`` in a subprocess
    (text output; ``input_text`` is its standard input)."""

    def run(
        *args: str,
        env: dict[str, str] | None = None,
        timeout: float = 300,
        input_text: str | None = None,
    ) -> subprocess.CompletedProcess:
        env = env or server_env()
        if pg.mode() == "postgresql" and "--data-dir" in args:
            env["DUALGUIDE_DATABASE_URL"] = pg.url_for(args[args.index("--data-dir") + 1])
        return subprocess.run(
            [*CLI, *args],
            cwd=ROOT,
            env=env,
            input=input_text,
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )

    return run


@pytest.fixture(scope="session")
def browser():  # noqa: ANN201 (a playwright Browser)
    """Headless Debian Chromium (no ``playwright install`` here)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        yield chromium
        chromium.close()

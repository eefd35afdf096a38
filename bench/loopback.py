"""A real study server on loopback in a subprocess, for the benchmarks and the fault tests.

    server = LoopbackServer(data_dir, learner_factory="tests/app/scripted_learners.py")
    tokens = make_study(data_dir, "bench", guidance="evaluative", budget=40, participants=4)
    server.start()                 # waits until the server answers
    ... httpx against server.url ...
    server.kill()                  # SIGKILL, as a crash would
    server.start()                 # same data folder, same port

The server is ``dualguide serve`` (the product's own command), so what is measured and
what is crashed is what people run. Studies are created directly in the data folder's
SQLite file (the same ``create_study`` the experimenter pages call), which works whether
or not the server is running (WAL).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import IO

import httpx

from sim.catalog import REACHING_SIM

ROOT = Path(__file__).resolve().parent.parent
SCRIPTED_FACTORY = str(ROOT / "tests" / "app" / "scripted_learners.py")


class ServerDidNotStart(RuntimeError):
    """The server subprocess exited or did not answer in time (its log tail is the message)."""


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


class LoopbackServer:
    """``dualguide serve`` on 127.0.0.1 with its own data folder, started and crashed at will.

    data_dir: the server's data folder (database, clips, checkpoints, logs).
    learner_factory: ``DUALGUIDE_LEARNER_FACTORY`` ('' = the real learners).
    env: further environment variables (``DUALGUIDE_*`` settings).
    nice: niceness of the server process (benchmarks share 2 cores with other work).

    The server does not make first queries nor draw other tasks' clips in the background
    while it is idle (``DUALGUIDE_PREPARE_FIRST_QUERIES=0``,
    ``DUALGUIDE_PREPARE_CLIPS_AHEAD=0`` unless ``env`` says otherwise): a measurement
    makes them where it says so (``dualguide study prepare``), not by the timing of its
    server's idle seconds.
    """

    def __init__(
        self,
        data_dir: Path,
        learner_factory: str = SCRIPTED_FACTORY,
        env: Mapping[str, str] | None = None,
        port: int | None = None,
        nice: int = 0,
        log_path: Path | None = None,
        wrap: list[str] | None = None,
        preexec_fn=None,  # noqa: ANN001 (a callable run in the child before exec)
    ) -> None:
        self.data_dir = Path(data_dir)
        self._log_path = Path(log_path) if log_path else None
        self.wrap = list(wrap or [])
        self.preexec_fn = preexec_fn
        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.nice = nice
        self.env = dict(os.environ)
        self.env.update(
            DUALGUIDE_LEARNER_FACTORY=learner_factory,
            MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"),
            PYOPENGL_PLATFORM=os.environ.get("PYOPENGL_PLATFORM", "egl"),
            OMP_NUM_THREADS="1",
            PYTHONUNBUFFERED="1",
            DUALGUIDE_PREPARE_FIRST_QUERIES="0",
            DUALGUIDE_PREPARE_CLIPS_AHEAD="0",
        )
        self.env.update(env or {})
        self.process: subprocess.Popen | None = None
        self._log: IO[bytes] | None = None
        self.starts = 0

    @property
    def log_path(self) -> Path:
        """Where the server's stdout/stderr go (appended across restarts)."""
        return self._log_path or self.data_dir / "server.log"

    def start(self, timeout_s: float = 90.0, ready: tuple[int, ...] = (200,)) -> float:
        """Start the server and wait until it answers (status in ``ready``); the seconds taken."""
        if self.process is not None and self.process.poll() is None:
            raise RuntimeError("the server is running already")
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, "ab")  # noqa: SIM115 (closed in _closed)
        code = "from app.cli import main; main()"
        cmd = [sys.executable, "-c", code, "serve", "--port", str(self.port)]
        cmd += ["--data-dir", str(self.data_dir)]
        if self.nice:
            cmd = ["nice", "-n", str(self.nice), *cmd]
        cmd = [*self.wrap, *cmd]
        began = time.monotonic()
        self.process = subprocess.Popen(
            cmd,
            cwd=ROOT,
            env=self.env,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            preexec_fn=self.preexec_fn,
        )
        self.starts += 1
        while time.monotonic() - began < timeout_s:
            if self.process.poll() is not None:
                self._closed()
                raise ServerDidNotStart(
                    f"server exited ({self.process.returncode}):\n{self.tail()}"
                )
            try:
                if httpx.get(f"{self.url}/admin/login", timeout=2.0).status_code in ready:
                    return time.monotonic() - began
            except httpx.HTTPError:
                pass
            time.sleep(0.05)
        self.kill()
        raise ServerDidNotStart(f"no answer within {timeout_s:.0f} s:\n{self.tail()}")

    def kill(self) -> None:
        """SIGKILL the server (its workers die with it: PR_SET_PDEATHSIG)."""
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGKILL)
            self.process.wait(timeout=30)
        self._closed()

    def stop(self) -> None:
        """Stop the server politely (SIGTERM), killing it if it lingers."""
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=30)
        self._closed()

    def alive(self) -> bool:
        """Whether the server process is running."""
        return self.process is not None and self.process.poll() is None

    def tail(self, chars: int = 3000) -> str:
        """The end of the server's log."""
        try:
            return self.log_path.read_text(errors="replace")[-chars:]
        except OSError:
            return ""

    def _closed(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None

    def __enter__(self) -> LoopbackServer:
        self.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.stop()


def make_study(
    data_dir: Path,
    name: str,
    task: str = REACHING_SIM.name,
    guidance: str = "evaluative",
    budget: int = 20,
    participants: int = 1,
    algos: list[str] | None = None,
) -> list[str]:
    """Create a study in the data folder's database; returns the participants' tokens."""
    from app.core.config import load_settings
    from app.db import make_engine, make_sessionmaker, session_scope, upgrade_to_head
    from app.services.studies import ConditionSpec, StudySpec, create_study

    settings = load_settings(data_dir=Path(data_dir))
    upgrade_to_head(settings.database_url)
    engine = make_engine(settings.database_url)
    conditions = None
    if algos:
        conditions = [ConditionSpec(label=a, algo=a, budget=budget) for a in algos]
    spec = StudySpec(
        name=name,
        task=task,
        guidance=guidance,
        budget=budget,
        n_participants=participants,
        conditions=conditions,
    )
    try:
        with session_scope(make_sessionmaker(engine)) as db:
            study = create_study(db, spec)
            tokens = [p.token for p in study.participants]
    finally:
        engine.dispose()
    return tokens


def load_module(path: Path, name: str):  # noqa: ANN201 (a module)
    """Import a file of ``bench/`` by path (tests run with --import-mode=importlib)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module

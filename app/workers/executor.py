"""Where trial workers run: this server's processes (default) or Ray actors on a cluster.

The supervisor decides *which* trials run (``app.workers.supervisor``); an executor
decides *where*, and answers three questions: start a worker for a trial under a lease
(``spawn``, returning a ``WorkerHandle``: its exit code once it ended, ``stop``, where it
runs), how many workers may run now (``capacity``), and how an answer committed by a web
process reaches the worker (``deliver``).

- ``local`` (``DUALGUIDE_EXECUTOR=local``, the default): the supervisor's forked worker
  processes, at most ``max_concurrent_learners``; a worker polls the database for its
  answer (one machine, one database).
- ``ray`` (``DUALGUIDE_EXECUTOR=ray``, ``DUALGUIDE_RAY_ADDRESS``): one Ray actor per trial,
  requesting one CPU, placed with Ray's SPREAD strategy on any node with a free CPU; as
  many run at once as the cluster has CPUs free. The database stays the source of truth:
  the web process commits an answer, then calls the actor (``TrialActor.deliver``, by the
  actor's name, so any web process can); the actor re-reads the database only every few
  seconds as a safety net. Its clips go into the database beside their query row
  (``StoredClip``: the web server serves them from there when its own folder lacks the
  file) and its checkpoint folder after every answer (``StoredCheckpoint``): a node that
  dies loses nothing committed, its actors' calls fail, the supervisor queues their
  trials again, and the new actor on another node unpacks the last checkpoint and
  resumes, the recorded answers answering the queries asked again at once.

Nodes need the project installed (the same version) and must reach the database; a
cluster's database is PostgreSQL (SQLite is one machine's file).
"""

from __future__ import annotations

import logging
import os
import socket
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from app.contracts.trial_files import pack_folder, unpack_folder

log = logging.getLogger("dualguide.executor")

RAY_NAMESPACE = "dualguide"


class WorkerHandle(Protocol):
    """One running trial worker, as the supervisor sees it."""

    where: str

    @property
    def exitcode(self) -> int | None:
        """None while it runs; 0 finished or stopped on a lost lease, else crashed."""
        ...

    def stop(self) -> None:
        """End it now (and wait until it has)."""
        ...

    def close(self) -> None:
        """Release what is left of it after it ended."""
        ...


class ProcessHandle:
    """A local worker process (``multiprocessing``)."""

    def __init__(self, process: Any) -> None:
        self.process = process
        self.pid = process.pid
        self.where = f"{socket.gethostname()} pid {process.pid}"

    @property
    def exitcode(self) -> int | None:
        return self.process.exitcode

    def stop(self) -> None:
        process = self.process
        if process.exitcode is None:
            process.terminate()
            process.join(timeout=3)
            if process.exitcode is None:
                process.kill()
                process.join()
        process.close()

    def close(self) -> None:
        self.process.close()


class AnswerInbox:
    """Answers delivered to a worker by call, keyed by query id (thread-safe).

    recheck_s: how often the waiting teacher still reads the database (a safety net).
    """

    def __init__(self, recheck_s: float = 2.0) -> None:
        self.recheck_s = recheck_s
        self._answers: dict[int, int] = {}
        self._changed = threading.Condition()

    def deliver(self, query_id: int, answer: int) -> None:
        with self._changed:
            self._answers[int(query_id)] = int(answer)
            self._changed.notify_all()

    def take(self, query_id: int) -> int | None:
        with self._changed:
            return self._answers.pop(int(query_id), None)

    def wait(self, query_id: int, timeout: float) -> None:
        """Return when an answer for ``query_id`` is there or ``timeout`` has passed."""
        with self._changed:
            self._changed.wait_for(lambda: int(query_id) in self._answers, timeout=timeout)


class RemoteTrial:
    """What a trial running away from the web server needs: inbox, clip and checkpoint stores.

    node: where it runs (shown on the experimenter's page).
    """

    def __init__(self, node: str, inbox: AnswerInbox | None = None) -> None:
        self.node = node
        self.inbox = inbox or AnswerInbox()

    @staticmethod
    def store_clip(db: Any, rel: str, path: Path) -> None:
        """Keep the clip at ``path`` in the database under ``rel`` (the query's transaction)."""
        from app.models import StoredClip

        db.merge(StoredClip(path=rel, data=path.read_bytes()))

    @staticmethod
    def restore_checkpoint(sessions: Any, trial_id: int, folder: Path) -> bool:
        """Unpack the trial's stored checkpoint into an empty ``folder``; True if there was one."""
        from app.models import StoredCheckpoint

        if any(folder.iterdir()):
            return False
        with sessions() as db:
            stored = db.get(StoredCheckpoint, trial_id)
            data = stored.data if stored is not None else None
        if data is None:
            return False
        unpack_folder(data, folder)
        log.info("trial %s: checkpoint restored from the database", trial_id)
        return True

    @staticmethod
    def checkpoint_saver(sessions: Any, trial_id: int, folder: Path) -> Callable[[int], None]:
        """``on_ask`` hook: store the checkpoint folder when it changed since the last query.

        The learners save after every answer, before they train on to the next query, so
        at a query the folder holds everything answered so far.
        """
        from app.models import StoredCheckpoint, utcnow

        seen: dict[str, Any] = {"stamp": None}

        def save(_seq: int) -> None:
            files = [p for p in folder.rglob("*") if p.is_file()]
            stamp = tuple(sorted((str(p), p.stat().st_mtime_ns, p.stat().st_size) for p in files))
            if not files or stamp == seen["stamp"]:
                return
            data = pack_folder(folder)
            with sessions() as db:
                db.merge(StoredCheckpoint(trial_id=trial_id, data=data, saved_at=utcnow()))
                db.commit()
            seen["stamp"] = stamp

        return save


class TrialActor:
    """A Ray actor running one trial (``run``) and taking its answers (``deliver``).

    Threaded (``max_concurrency``), so ``deliver`` is served while ``run`` trains.
    Its files go to a folder of its own node (no shared file system assumed).
    """

    def __init__(self) -> None:
        import ray

        context = ray.get_runtime_context()
        self.node_id = context.get_node_id()
        self.node = f"{ray.util.get_node_ip_address()} node {self.node_id[:8]}"
        self.remote = RemoteTrial(self.node)

    def run(self, trial_id: int, token: str, settings: Any) -> int:
        """Run the trial (``app.workers.run_trial.run``); its exit code."""
        from app.workers.run_trial import run

        local = Path(tempfile.gettempdir()) / "dualguide-ray" / self.node_id[:16]
        settings = settings.model_copy(update={"data_dir": local})
        self.remote.inbox.recheck_s = settings.answer_recheck_s
        try:  # exactly the workers' niceness (Ray starts workers at 15; lowering needs root)
            os.setpriority(os.PRIO_PROCESS, 0, int(settings.worker_nice))
        except OSError:
            pass
        return run(trial_id, token, settings, remote=self.remote)

    def deliver(self, query_id: int, answer: int) -> None:
        """An answer the web server has committed."""
        self.remote.inbox.deliver(query_id, answer)

    def where(self) -> str:
        return self.node


def actor_name(trial_id: int, token: str) -> str:
    """The Ray name of the actor running ``trial_id`` under lease ``token``."""
    return f"trial-{trial_id}-{token}"


class RayHandle:
    """A trial's Ray actor and the reference to its ``run`` result."""

    def __init__(self, actor: Any, result: Any) -> None:
        self.actor, self.result = actor, result
        self.where = "ray"
        self._code: int | None = None

    @property
    def exitcode(self) -> int | None:
        import ray

        if self._code is not None:
            return self._code
        done, _ = ray.wait([self.result], timeout=0)
        if not done:
            return None
        try:
            self._code = int(ray.get(self.result))
        except Exception as exc:  # the actor or its node died, or run() raised
            log.warning("trial actor ended: %s", str(exc).splitlines()[0] if str(exc) else exc)
            self._code = 1
        return self._code

    def stop(self) -> None:
        import ray

        try:
            ray.kill(self.actor, no_restart=True)
        except Exception:  # already gone
            pass

    def close(self) -> None:
        self.stop()


class LocalExecutor:
    """Worker processes of this server, at most ``max_concurrent_learners`` at once."""

    name = "local"

    def __init__(self, settings: Any) -> None:
        self.settings = settings

    def capacity(self, running: int) -> int:
        return self.settings.max_concurrent_learners

    def deliver(self, trial_id: int, token: str | None, query_id: int, answer: int) -> None:
        """Nothing: a local worker reads its answer from the database."""


class RayExecutor:
    """One Ray actor per trial on a Ray cluster (``ray_address``) or a local Ray."""

    name = "ray"

    def __init__(self, settings: Any) -> None:
        self.settings = settings
        self._started = False
        self._capacity_at, self._free = 0.0, 0

    def _ray(self) -> Any:
        import ray

        if not ray.is_initialized():
            kwargs: dict[str, Any] = {
                "namespace": RAY_NAMESPACE,
                "include_dashboard": False,
                "log_to_driver": False,
                "configure_logging": False,
            }
            if self.settings.ray_address:
                kwargs["address"] = self.settings.ray_address
            else:  # a local Ray: its workers at the trial workers' niceness, not Ray's 15
                os.environ.setdefault("RAY_worker_niceness", str(self.settings.worker_nice))
            ray.init(**kwargs)
            self._started = True
        return ray

    def spawn(self, trial_id: int, token: str, settings: Any) -> RayHandle:
        ray = self._ray()
        from app.guidance import PLUGINS_ENV

        actor_class = ray.remote(TrialActor)
        options: dict[str, Any] = {}
        plugins = os.environ.get(PLUGINS_ENV)
        if plugins:  # an actor on another node knows the server's guidance types too
            options["runtime_env"] = {"env_vars": {PLUGINS_ENV: plugins}}
        actor = actor_class.options(
            name=actor_name(trial_id, token),
            namespace=RAY_NAMESPACE,
            num_cpus=1,
            max_concurrency=4,
            max_restarts=0,
            scheduling_strategy="SPREAD",
            **options,
        ).remote()
        return RayHandle(actor, actor.run.remote(trial_id, token, settings))

    def capacity(self, running: int) -> int:
        """The running actors plus the cluster's free CPUs (asked at most once a second)."""
        ray = self._ray()
        now = time.monotonic()
        if now - self._capacity_at >= 1.0:
            self._free = int(ray.available_resources().get("CPU", 0))
            self._capacity_at = now
        return running + self._free

    def consume(self, n: int = 1) -> None:
        """Count CPUs just claimed by new actors until the next look at the cluster."""
        self._free = max(0, self._free - n)

    def deliver(self, trial_id: int, token: str | None, query_id: int, answer: int) -> None:
        """Call the trial's actor with a committed answer (no actor: its successor reads it)."""
        if not token:
            return
        ray = self._ray()
        try:
            actor = ray.get_actor(actor_name(trial_id, token), namespace=RAY_NAMESPACE)
        except ValueError:
            return
        actor.deliver.remote(query_id, answer)

    def shutdown(self) -> None:
        if self._started:
            import ray

            ray.shutdown()
            self._started = False


def make_executor(settings: Any) -> LocalExecutor | RayExecutor:
    """The executor ``settings.executor`` names."""
    return RayExecutor(settings) if settings.executor == "ray" else LocalExecutor(settings)

"""TEST-ONLY stand-ins for a supervisor's worker processes, ended by the test.

``spawned = fake_workers(supervisor)`` makes the supervisor start a :class:`Handle`
instead of a process for each trial (``spawned``: the trial ids, in order;
``supervisor.handles[trial_id]``: the latest handle of a trial), so a test can call its
``tick()`` on database states it sets up and decide when and how each worker ends.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


class Handle:
    """A worker: ``exitcode`` None until the test sets ``code`` (or ``on_exit_look`` does)."""

    where = "test"

    def __init__(self) -> None:
        self.code: int | None = None
        self.stopped = False
        #: called once, at the supervisor's next look at the exit code (then cleared)
        self.on_exit_look: Callable[[], None] | None = None

    @property
    def exitcode(self) -> int | None:
        if self.on_exit_look is not None:
            hook, self.on_exit_look = self.on_exit_look, None
            hook()
        return self.code

    def stop(self) -> None:
        self.stopped = True
        self.code = -15

    def close(self) -> None:
        pass


def fake_workers(supervisor: Any) -> list[int]:
    """Make ``supervisor`` start :class:`Handle` workers; the list of trials started.

    Each one's start is written at once, as a worker's first write (``run_trial.run``):
    its node and a heartbeat.
    """
    from app.models import Trial, utcnow
    from app.workers.supervisor import _Worker

    spawned: list[int] = []
    supervisor.handles = {}

    def spawn(trial_id: int, token: str) -> _Worker:
        spawned.append(trial_id)
        supervisor.handles[trial_id] = Handle()
        with supervisor.sessions() as db:
            trial = db.get(Trial, trial_id)
            trial.worker_node, trial.heartbeat_at = "test", utcnow()
            db.commit()
        return _Worker(process=supervisor.handles[trial_id], token=token)

    supervisor._spawn = spawn
    return spawned

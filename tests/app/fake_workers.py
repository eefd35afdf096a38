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


def two_participant_study(tmp_path: Any, task: str | None = None, **settings: Any) -> tuple:
    """A supervisor with :func:`fake_workers` over a new two-participant study of two DREF
    trials each, on a real SQLite file under ``tmp_path``; ``task`` (a real one) configures
    the arm. Returns (supervisor, sessions, [[trial ids of participant 1], [of 2]], spawned);
    release ``supervisor.lock`` when done."""
    from pathlib import Path

    from app.core.config import Settings
    from app.db import make_engine, make_sessionmaker, upgrade_to_head
    from app.services.studies import ConditionSpec, StudySpec, create_study
    from app.workers.supervisor import Supervisor

    resolved = Settings(
        data_dir=tmp_path / "data",
        learner_factory=str(Path(__file__).with_name("scripted_learners.py")),
        prepare_clips=False,
        clip_cache=False,
        **settings,
    ).resolved()
    upgrade_to_head(resolved.database_url)
    sessions = make_sessionmaker(make_engine(resolved.database_url))
    spec = StudySpec(
        name=task or "study",
        **({"task": task} if task else {}),
        conditions=[ConditionSpec(label=n, algo="dref", budget=8) for n in ("A", "B")],
        n_participants=2,
    )
    with sessions() as db:
        made = create_study(db, spec, robot_configured=task is not None)
        db.commit()
        ids = [[t.id for t in p.trials] for p in made.participants]
    supervisor = Supervisor(resolved, sessions)
    return supervisor, sessions, ids, fake_workers(supervisor)


def start(sessions: Any, trial_id: int) -> None:
    """The participant of ``trial_id`` presses Start (their first trial is queued)."""
    from app.models import Trial
    from app.services import flow

    with sessions() as db:
        flow.start(db, db.get(Trial, trial_id).participant)
        db.commit()

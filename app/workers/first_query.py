"""Each participant's first query made before the server runs it: Start shows it at once.

A trial's first query is decided by its seed and condition alone (no answer comes before
it), so it can be made ahead: :func:`prepare` runs a trial's real learner, with the web
teacher's own clip drawing and look-ahead, up to its first query, and leaves that query
on disk as the trial's *first* candidate with each answer's next query beside it
(:mod:`app.services.next_query`); the participant's Start stores it, and the first answer
stores the next one. ``dualguide study create`` does it for every participant's first
trial (``--no-prepare``: not), ``dualguide study prepare`` for a study made otherwise, and
the server in the background while it runs no trial (``Settings.prepare_first_queries``,
niceness 19: ``python -m app.workers.first_query TRIAL...``).

Why this is exact: the learner built here is the worker's (the same factory, spec, seed,
teacher look-ahead), and it stops at its first question; the worker that runs the trial
later takes the same steps to the same query, finds it stored, and checks it
(``WebTeacher._ask`` logs a stored query that is not the learner's). A candidate records
the settings it was made under (``next_query.fingerprint``) and is removed unused under
others. Not made for a trial that starts with a catch query, one already started or with
a query stored, nor for a real arm's task (``next_query.first_queries``). One process
makes a trial's at a time (a lock file beside its clips); one that finds the trial started
once its query is drawn leaves nothing.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import logging
import os
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from app.core.version import sha256_of
from app.models import Query, Trial
from app.services import next_query
from app.status import TrialStatus
from app.workers.web_teacher import WebTeacher

log = logging.getLogger("dualguide.first_query")

#: How long the answers' branches may run after the first query is drawn (seconds).
BRANCH_LIMIT_S = 30.0


class Prepared(Exception):
    """The first query is on disk: the learner stops here."""


class Skipped(Exception):
    """This trial's first query cannot be made ahead (it starts with a catch query)."""


class FirstQueryTeacher(WebTeacher):
    """The web teacher of a trial run ahead: draws the first query to disk, then stops.

    No database row is written and no lease is held: the query goes to the trial's first
    candidate (``next_query.record_path(..., 0, None)``), the next query of each answer
    (the look-ahead's branches, evaluative or preference) to the answers' candidates.
    Nothing is left once the trial has started meanwhile (its worker makes its own).
    """

    def __init__(self, *args: Any, fingerprint: dict[str, Any], **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.fingerprint = fingerprint

    def check_lease(self, session: Session | None = None) -> None:
        """No lease: nothing runs the trial yet."""

    def _ask(
        self,
        kind: Any,
        step: int,
        abstract_state: list[int] | None,
        info: dict[str, Any],
        clips: list[list[Any]],
        stops_at_step: bool = False,
    ) -> int:
        if self.catch is not None and self.catch.due(0):
            raise Skipped("the trial starts with a catch query")
        self.asked += 1
        paths = []
        for which, snapshots in zip("ab", clips, strict=False):
            rel = next_query.clip_name(self.trial_id, 0, None, which)
            (self.clips_dir / rel).parent.mkdir(parents=True, exist_ok=True)
            self._draw(kind, list(snapshots)[-self.max_frames :], rel)
            paths.append(rel)
        self._run_ahead(len(set(kind.key_answers().values())))
        if not self._still_to_start():  # started meanwhile: its worker asks it itself
            for rel in paths:
                (self.clips_dir / rel).unlink(missing_ok=True)
            raise Skipped("the trial started meanwhile")
        self._left.clear()
        self._leave_next(0)
        row = {
            "kind": kind.name,
            "step": int(step),
            "abstract_state": abstract_state,
            "info": info,
            "stops_at_step": bool(stops_at_step),
            "clips": paths,
            "sha256": [sha256_of(self.clips_dir / rel) for rel in paths],
            "fingerprint": self.fingerprint,
        }
        next_query.write(self.clips_dir, self.trial_id, 0, None, row)  # (last: all is there)
        raise Prepared

    def _run_ahead(self, answers: int) -> None:
        """Run the look-ahead until each of the ``answers`` answers' next query is drawn,
        or it has nothing left to do."""
        ahead = self.look_ahead
        if ahead is None or not hasattr(ahead, "ready_next"):
            return
        if hasattr(ahead, "start_after_s"):  # (no one is watching: no reason to wait)
            ahead.start_after_s = 0.0
        deadline = time.monotonic() + BRANCH_LIMIT_S
        while time.monotonic() < deadline and not getattr(ahead, "broken", False):
            left = ahead.work(0.5)
            if len(list(ahead.ready_next())) >= answers or left > 0.25:
                break  # (every answer's is drawn, or nothing is left to do)

    def _still_to_start(self) -> bool:
        with self.sessions() as db:
            trial = db.get(Trial, self.trial_id)
            stored = db.scalar(select(Query.id).where(Query.trial_id == self.trial_id).limit(1))
            return trial is not None and trial.status == TrialStatus.PENDING and stored is None


def prepare(
    settings: Any,
    sessions: sessionmaker[Session],
    trial_ids: Iterable[int],
    advance: Callable[[int, str], None] | None = None,
) -> dict[str, int]:
    """Make each trial's first query (and its answers' next ones) ahead, in this process.

    ``advance(trial_id, outcome)`` after each trial ("made", "skipped" or "failed").
    Counts of each outcome. A trial that fails is logged and left to its worker; one that
    another process is making now is skipped.
    """
    from app.workers.factory import load_factory

    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    factory = load_factory(settings.learner_factory)
    fingerprint = next_query.fingerprint(settings)
    renderers: dict[str, Any] = {}  # one per task (a GL context each)
    counts = {"made": 0, "skipped": 0, "failed": 0}
    try:
        for trial_id in trial_ids:
            try:
                with _making(settings.clips_dir, trial_id) as mine:
                    outcome = (
                        _prepare_one(settings, sessions, trial_id, factory, fingerprint, renderers)
                        if mine
                        else "skipped"
                    )
            except Exception:  # noqa: BLE001 (the trial's worker makes its first query itself)
                log.exception("trial %s: its first query could not be made ahead", trial_id)
                outcome = "failed"
            counts[outcome] += 1
            if advance is not None:
                advance(trial_id, outcome)
    finally:
        for renderer in renderers.values():
            close = getattr(renderer, "close", None)
            if close is not None:
                close()
    return counts


@contextlib.contextmanager
def _making(clips_dir: Path, trial_id: int) -> Iterator[bool]:
    """Whether this process may make the trial's first query now (an exclusive lock on
    ``<clips>/<trial>/.first.lock``, released when this process ends, however it ends)."""
    folder = Path(clips_dir) / str(trial_id)
    folder.mkdir(parents=True, exist_ok=True)
    fd = os.open(folder / ".first.lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        yield True
    finally:
        os.close(fd)


def _prepare_one(
    settings: Any,
    sessions: sessionmaker[Session],
    trial_id: int,
    factory: Any,
    fingerprint: dict[str, Any],
    renderers: dict[str, Any],
) -> str:
    from app.workers.look_ahead import look_ahead_for
    from app.workers.run_trial import catch_plan, trial_spec
    from sim.catalog import ALL_TASKS

    with sessions() as db:
        trial = db.get(Trial, trial_id)
        if trial is None or trial.status != TrialStatus.PENDING:
            return "skipped"
        spec = trial_spec(trial, settings)
        catch_rate = trial.participant.study.catch_rate or 0.0
    entry = ALL_TASKS.get(spec.task)
    if entry is None or entry.real:  # (a real arm's first query is the world's, not the seed's)
        return "skipped"
    with tempfile.TemporaryDirectory(prefix=f"dg-first-{trial_id}-") as scratch:
        spec = replace(spec, checkpoint_dir=Path(scratch) / "checkpoint")
        spec.checkpoint_dir.mkdir()
        if spec.task not in renderers:
            renderers[spec.task] = factory.renderer(spec)
        teacher = FirstQueryTeacher(
            sessions,
            trial_id,
            "",
            settings.clips_dir,
            renderers[spec.task],
            max_frames=settings.clip_max_frames,
            clip_cache=(settings.cache or True) if settings.clip_cache else None,
            clip_cache_salt=getattr(factory, "clip_cache_salt", lambda _task: None)(spec.task),
            fingerprint=fingerprint,
        )
        mode = "0" if settings.look_ahead == "0" else "both"  # (every answer: no one waits)
        try:
            learner = factory.build(spec, teacher)
            teacher.catch = catch_plan(factory, spec, learner, catch_rate)
            teacher.look_ahead = look_ahead_for(
                learner, teacher, Path(scratch) / "ahead", spare=None, mode=mode
            )
            learner.run(lambda _info: None)
        except Prepared:
            return "made"
        except Skipped:
            return "skipped"
    return "skipped"  # (a learner that finished without asking)


def prepare_in_background(trial_ids: list[int], settings: Any) -> Any:
    """Start :func:`main` for ``trial_ids`` in a niceness-19 subprocess (returns it)."""
    from app.workers.prepare_clips import niced_process

    logs = Path(settings.data_dir) / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "app.workers.first_query", "--data-dir", str(settings.data_dir)]
    return niced_process([*cmd, *map(str, trial_ids)], logs / "first-queries.log")


def main(argv: list[str] | None = None) -> int:
    """``python -m app.workers.first_query --data-dir D TRIAL...`` (the server's settings
    from ``DUALGUIDE_*``): make those trials' first queries ahead."""
    from app.core.config import load_settings
    from app.db import make_engine, make_sessionmaker

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", type=Path, default=None)
    parser.add_argument("trials", nargs="+", type=int)
    args = parser.parse_args(argv)
    # stopped by the server (a trial started, or the server stops): its cleanup runs
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    settings = load_settings(data_dir=args.data_dir)
    engine = make_engine(settings.database_url)
    try:
        counts = prepare(
            settings,
            make_sessionmaker(engine),
            args.trials,
            advance=lambda trial, outcome: print(f"trial {trial}: {outcome}", flush=True),
        )
    finally:
        engine.dispose()
    print(f"first queries: {counts}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The supervisor: starts trial workers as background processes, caps them, restarts crashes.

It runs as one thread of the server and looks at the database every ``tick_s``:
queued trials get a worker while fewer than ``max_concurrent_learners`` run; a worker
that exited without finishing its trial is restarted (up to ``worker_max_restarts``
times, then the trial is marked failed); a worker whose trial was cancelled is stopped.
A worker that waits on a participant whose page has not polled for ``idle_pause_s`` is
stopped and its trial "paused" (the slot goes to someone else); the participant's next
visit queues it again and it resumes from its checkpoint on the same query.
On start it takes over trials a previous server left "running" (that server's workers
died with it): they are queued again and resume from their recorded answers.

A trial of a real task (Reaching-Real, Placing-Real) holds the robot arm while its
worker lives: one such trial at a time (the configured arm, ``Settings.robot``); other
real-task trials stay queued (their participants see "waiting for the robot") and the
lease passes on when the worker ends (finished, paused, crashed or stopped).

Several web processes may share one database: only the one holding the supervision lock
(``app.core.leadership``: a PostgreSQL advisory lock, or a file lock beside SQLite)
supervises; the others stand by, try the lock every tick, and the first to get it takes
over as above (within a tick of the holder's death). A standby still serves participants:
the presence it sees is written to ``trial.seen_at`` once a second, so the supervising
process does not pause a trial whose participant is on another process's pages.

Workers run ``Settings.worker_nice`` nicer than the server: the fork server is started
from a thread niced by that much (on Linux niceness is per thread, and a process inherits
its creating thread's), so importing the learner stack does not compete with the pages
either, and each worker is set to exactly that niceness when it starts. A trial's training
then takes only the CPU the web process leaves (Linux shares a session's CPU time by
niceness), and the participants' polls stay prompt.
"""

from __future__ import annotations

import logging
import os
import secrets
import threading
import time
from dataclasses import dataclass, field
from datetime import timedelta
from typing import Any

from sqlalchemy import and_, case, func, select, update
from sqlalchemy.orm import Session, aliased, sessionmaker

from app import guidance
from app.core.config import Settings
from app.core.leadership import supervision_lock
from app.models import Participant, Query, Response, Trial, as_utc, utcnow
from app.services import robot
from app.services.flow import is_current
from app.status import Phase, TrialStatus
from app.workers import fork_server
from app.workers.executor import ProcessHandle, WorkerHandle, make_executor
from app.workers.run_trial import process_entry

log = logging.getLogger("dualguide.supervisor")


@dataclass
class _Worker:
    process: WorkerHandle  # a local process or a Ray actor (app.workers.executor)
    token: str
    started: float = field(default_factory=time.monotonic)
    #: the unanswered query its participant is on, and since when (monotonic) this
    #: supervisor has seen it waiting (``Supervisor._unanswered``)
    waiting: tuple[int, float] | None = None


class Supervisor:
    """Keeps one worker process per running trial, at most ``max_concurrent_learners``."""

    def __init__(self, settings: Settings, sessions: sessionmaker[Session], tick_s: float = 0.25):
        self.settings = settings
        self.sessions = sessions
        self.tick_s = tick_s
        self.workers: dict[int, _Worker] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.last_seen: dict[int, float] = {}
        self._ctx = fork_server.context(preload=not settings.learner_factory)
        self.worker_priority = fork_server.worker_priority(settings)
        self.lock = supervision_lock(settings.database_url, settings.data_dir)
        self.executor = make_executor(settings)
        self.supervising = False
        # set once trial workers can start without first importing the learner stack
        self.workers_ready = threading.Event()
        self._unflushed: set[int] = set()
        self._flushed_at = 0.0
        self._prepared: set[str] = set()  # tasks whose preference clips were prepared
        self._preparing: Any = None  # the background prepare_clips process
        self._prepare_seen: int | None = -1  # the newest study looked at for clips
        self._ahead: Any = None  # the background drawing of other tasks' clips (idle time)
        self._ahead_tasks: list[str] = []
        self._ahead_done: set[str] = set()  # drawn ahead by this process
        self._ahead_stopped: list[Any] = []  # stopped, not reaped yet
        self._first_tried: set[int] = set()  # trials whose first query was made ahead here
        self._first_making: Any = None  # the background first_query process
        self._first_stopping = False  # it was told to stop
        self._first_batch: set[int] = set()  # the trials it was started for
        self._idle_since: float | None = None
        self._rerunning: set[int] = set()  # final evaluations run again (_start_evaluations)
        self._arm_said: dict[int, str] = {}  # the last decision logged per trial on the arm
        self._holder_said: tuple[int | None, str] | None = None

    def start(self) -> None:
        """Take the supervision lock if free (taking over left-over trials); start the thread."""
        self._lead_or_stand_by()
        self._thread = threading.Thread(target=self._run, name="supervisor", daemon=True)
        self._thread.start()

    def _take_over(self) -> None:
        """Queue the trials the previous supervisor left "running" (its workers are gone)."""
        with self.sessions() as db:
            for trial in db.scalars(select(Trial).where(Trial.status == TrialStatus.RUNNING)):
                trial.status = TrialStatus.QUEUED
                trial.worker_token = None
            db.commit()

    def _lead_or_stand_by(self) -> None:
        """Supervise while this process holds the lock; stand by (no workers) otherwise."""
        held = self.lock.acquire()
        if held and not self.supervising:
            self._take_over()
            self.supervising = True
            log.info("supervising trials (pid %s)", os.getpid())
        elif not held and self.supervising:
            # another process may supervise now: its new leases stop our workers anyway
            log.warning("supervision lock lost: stopping this process's workers")
            for worker in self.workers.values():
                self._kill(worker)
            self.workers.clear()
            self.supervising = False

    def stop(self) -> None:
        """Stop the thread and the workers; their trials are queued again for the next start."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        if self._preparing is not None and self._preparing.poll() is None:
            self._preparing.kill()  # (its clips so far are kept; the next start goes on)
            self._preparing.wait(timeout=5)
        self._stop_first_making(wait=True)
        self._stop_ahead(wait=True)
        with self._lock:
            for trial_id, worker in list(self.workers.items()):
                self._kill(worker)
                with self.sessions() as db:
                    trial = db.get(Trial, trial_id)
                    if trial is not None and trial.status == TrialStatus.RUNNING:
                        trial.status = TrialStatus.QUEUED
                        trial.worker_token = None
                    db.commit()
            self.workers.clear()
            self.supervising = False
            self.lock.release()
        if self.executor.name == "ray":
            self.executor.shutdown()

    def deliver(self, trial_id: int, token: str | None, query_id: int, answer: int) -> None:
        """A committed answer, handed to the trial's worker where it cannot poll (Ray)."""
        try:
            self.executor.deliver(trial_id, token, query_id, answer)
        except Exception:  # the worker reads it from the database instead
            log.exception("could not deliver the answer to query %s", query_id)

    def touch(self, trial_id: int) -> None:
        """The participant of this trial is looking at it now (their page polled)."""
        self.last_seen[trial_id] = time.monotonic()
        if not self.supervising:
            self._unflushed.add(trial_id)

    def _flush_presence(self, every_s: float = 1.0) -> None:
        """A standby writes the presence it saw to ``trial.seen_at`` (at most once a second)."""
        if self.supervising or not self._unflushed:
            return
        if time.monotonic() - self._flushed_at < every_s:
            return
        ids, self._unflushed = self._unflushed, set()
        with self.sessions() as db:
            db.execute(update(Trial).where(Trial.id.in_(ids)).values(seen_at=utcnow()))
            db.commit()
        self._flushed_at = time.monotonic()

    def _idle(self, db: Session, trial: Trial, worker: _Worker) -> bool:
        """Whether the worker waits on a participant who has been away too long."""
        seen = max(self.last_seen.get(trial.id, 0.0), worker.started)
        if time.monotonic() - seen < self.settings.idle_pause_s:
            return False
        elsewhere = as_utc(trial.seen_at)  # seen by a standby web process
        if elsewhere and (utcnow() - elsewhere).total_seconds() < self.settings.idle_pause_s:
            return False
        asked = db.scalar(select(func.count()).select_from(Query).where(Query.trial_id == trial.id))
        answered = db.scalar(
            select(func.count()).select_from(Response).join(Query).where(Query.trial_id == trial.id)
        )
        return bool(asked and answered < asked)

    def workers_state(self) -> str:
        """ "off" (not started), "starting" (the fork server warms up), "ready", "standby"."""
        if self._thread is None:
            return "off"
        if not self.workers_ready.is_set():
            return "starting"
        return "ready" if self.supervising else "standby"

    def running(self) -> int:
        """How many workers are alive."""
        return len(self.workers)

    def _run(self) -> None:
        if self.executor.name == "local":
            try:
                self.warm_up()
            except Exception:  # a worker start will report the problem
                log.exception("fork server warm-up failed")
        self.workers_ready.set()
        self._loop()

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                with self._lock:
                    self._lead_or_stand_by()
                    if self.supervising:
                        self.tick()
                self._flush_presence()
            except Exception:  # keep supervising; the next tick retries
                log.exception("supervisor tick failed")
            self._stop.wait(self.tick_s)

    def tick(self) -> None:
        """One round: reap exited workers, stop cancelled ones, start queued trials."""
        with self.sessions() as db:
            self._reap(db)
            self._prestart_early(db)
            self._start_queued(db)
            self._start_evaluations(db)
            self._prepare_clips(db)
            self._use_idle_time(db)
            db.commit()

    def _prepare_clips(self, db: Session) -> None:
        """Draw the preference studies' candidate clips into the machine's clip cache, in a
        niceness-19 process, once per task and process (``app.workers.prepare_clips``);
        looked at again whenever a study was added, so a study made in the browser has its
        drawing started within a tick."""
        if (
            not (self.settings.prepare_clips and self.settings.clip_cache)
            or self.executor.name != "local"
        ):
            return
        if self._preparing is not None and self._preparing.poll() is None:
            return
        from app.models import Study
        from app.workers.prepare_clips import iter_tasks, prepare_in_background

        newest = db.scalar(select(func.max(Study.id)))
        if newest == self._prepare_seen:
            return
        todo = [t for t in iter_tasks(db.scalars(select(Study))) if t not in self._prepared]
        if todo:
            self._stop_ahead()  # (what it drew is kept; these tasks first)
            self._preparing = prepare_in_background(todo, self.settings)
            self._prepared.update(todo)
            log.info("preparing the preference clips of %s in the background", ", ".join(todo))
        self._prepare_seen = newest  # (once started: a failed start is tried again)

    def _use_idle_time(self, db: Session, idle_s: float = 10.0) -> None:
        """Once the server has run no trial for ``idle_s``, work ahead in a niceness-19
        process: first the first queries of the participants yet to start
        (``_prepare_first_queries``), then the clips of tasks no preference study has yet
        (``_draw_clips_ahead``). Both stop when a trial is queued (the cores are its
        participant's; what is made so far is kept) and go on the next time it is idle."""
        local = self.executor.name == "local"
        first = self.settings.prepare_first_queries and local
        ahead = (
            self.settings.prepare_clips_ahead
            and self.settings.prepare_clips
            and self.settings.clip_cache
            and local
        )
        if not (first or ahead):
            return
        busy = db.scalar(
            select(func.count())
            .select_from(Trial)
            .where(Trial.status.in_((TrialStatus.QUEUED, TrialStatus.RUNNING)))
        )
        if busy:  # the cores are the participants' now (what is made so far is kept)
            self._stop_first_making()
            self._stop_ahead()
        if self._first_making is not None and self._first_making.poll() is None:
            return
        drawing = self._ahead_running()
        now = time.monotonic()
        if busy or self._idle_since is None:
            self._idle_since = None if busy else now
            return
        if now - self._idle_since < idle_s:
            return
        self._idle_since = now  # (looked again only after another idle_s)
        if first and self._prepare_first_queries(db):
            return  # (the clips ahead go on once the first queries are made)
        if ahead and not drawing:
            self._draw_clips_ahead(db)

    def _prepare_first_queries(self, db: Session) -> bool:
        """Make the first queries of the participants yet to start, in the background
        (``app.workers.first_query``): their Start then shows the first clip at once, also
        after the server restarts. Each trial is tried once per process (one that fails is
        left to its worker); one cut short is tried again. The drawing ahead stops for them
        (they come first). Whether it started any."""
        from app.models import Study
        from app.services.next_query import first_queries
        from app.workers.first_query import prepare_in_background

        todo = [
            trial
            for study in db.scalars(select(Study.id))
            for trial in first_queries(db, study, self.settings)[1]
            if trial not in self._first_tried
        ]
        if not todo:
            return False
        self._stop_ahead()
        self._first_tried.update(todo)
        self._first_batch = set(todo)
        self._first_making = prepare_in_background(todo, self.settings)
        self._first_stopping = False
        log.info("making %d participants' first queries in the background", len(todo))
        return True

    def _draw_clips_ahead(self, db: Session) -> None:
        """Draw the candidate preference clips of every simulated task not drawn on this
        machine yet (``app.workers.prepare_clips``): a preference study made later, in the
        browser and tried at once, finds its task's ready. The tasks of the server's
        studies first (the demo's Reaching-Sim on a fresh machine), then the others; each
        once per process unless cut short (a finished cache is not drawn again)."""
        from app.models import Study
        from app.workers.learners import clip_cache_salt
        from app.workers.prepare_clips import prepare_in_background, read_status
        from sim.catalog import TASK_NAMES

        if self._preparing is not None and self._preparing.poll() is None:
            return
        used = list(dict.fromkeys(db.scalars(select(Study.task))))
        todo = []
        for task in [*(t for t in used if t in TASK_NAMES), *TASK_NAMES]:
            if task in todo or task in self._prepared or task in self._ahead_done:
                continue
            status = read_status(task, self.settings.cache)
            if status is not None and status["done"] >= status["total"]:
                continue
            if clip_cache_salt(task) is not None:
                todo.append(task)
        if todo:
            self._ahead_tasks = todo
            self._ahead = prepare_in_background(todo, self.settings)
            log.info("drawing the preference clips of %s ahead (idle)", ", ".join(todo))

    def _ahead_running(self) -> bool:
        """Whether the drawing ahead runs; one that ended by itself is not started again
        (each task that failed in it is logged in its log)."""
        self._ahead_stopped = [p for p in self._ahead_stopped if p.poll() is None]
        if self._ahead is None:
            return False
        if self._ahead.poll() is None:
            return True
        self._ahead_done.update(self._ahead_tasks)  # (finished: not drawn again)
        self._ahead = None
        return False

    def _stop_ahead(self, wait: bool = False) -> None:
        """Stop the drawing ahead, if it runs (SIGTERM: it removes its scratch files and
        exits; a later look reaps it). Its clips so far are kept: the next idle time goes
        on from there. wait: until it has exited (killed after 5 s)."""
        if self._ahead is not None and self._ahead.poll() is None:
            self._ahead.terminate()
            self._ahead_stopped.append(self._ahead)
        self._ahead = None
        if wait:
            for process in self._ahead_stopped:
                try:
                    process.wait(timeout=5)
                except Exception:  # noqa: BLE001 (it did not stop in time)
                    process.kill()
                    process.wait(timeout=5)
            self._ahead_stopped = []

    def _stop_first_making(self, wait: bool = False) -> None:
        """Stop the background making of first queries, if it runs (SIGTERM: it cleans up
        and exits; a later ``poll`` reaps it). wait: until it has exited (killed after 5 s)."""
        making = self._first_making
        if making is None or making.poll() is not None:
            return
        if not self._first_stopping:
            making.terminate()
            self._first_stopping = True
            self._first_tried -= self._first_batch  # (cut short: tried again when idle)
        if wait:
            try:
                making.wait(timeout=5)
            except Exception:  # noqa: BLE001 (it did not stop in time)
                making.kill()
                making.wait(timeout=5)

    def _prestart_early(self, db: Session) -> None:
        """``prestart_early="auto"``: queue the next trial of each participant whose current
        trial is under way (its first query stored), while the trials that compute leave a
        core for it. Waiting for the first query keeps the build off that query's wait; the
        trial then waits at its own first query for the "Continue" click.

        A trial computes while it is queued, or running without a query waiting for its
        participant's answer: a worker waiting on an answer only polls for it. Measured
        (``bench.browser_wait --look-s 1.5``, four participants on two cores): with every
        running trial counted, four trials never left a core, and each "Continue" waited
        for the next trial's worker to start (p95 4.2-5.8 s) while the machine was 70 %
        busy. A trial started ahead also needs a worker slot (``max_concurrent_learners``).

        It runs at the workers' niceness: measured, 10 more starved it (with one participant
        on two cores the browser's looping videos and the server kept both cores busy, the
        build did not finish within the current trial, and the next trial's first query
        came 2 s after "Continue" instead of before it)."""
        if self.settings.prestart_early != "auto" or not self.settings.prestart:
            return
        cores = os.cpu_count() or 1
        # a Ray actor holds its CPU for its whole life, waiting or not: there every running
        # trial counts (a local worker waiting on an answer leaves its core to the others)
        busy = computing_trials(db, waiting_counts=self.executor.name == "ray")
        room = cores - busy
        if room <= 0:
            return
        current = aliased(Trial)
        asked = select(Query.id).where(Query.trial_id == current.id).exists()
        nexts = db.scalars(
            select(Trial)
            .join(Participant, Participant.id == Trial.participant_id)
            .join(
                current,
                and_(
                    current.participant_id == Trial.participant_id,
                    current.position == Participant.current_position,
                ),
            )
            .where(
                Participant.phase == Phase.TRIAL,
                Trial.position == Participant.current_position + 1,
                Trial.status == TrialStatus.PENDING,
                current.status == TrialStatus.RUNNING,
                asked,
            )
            .order_by(Trial.id)
            .limit(room)
        ).all()
        nexts = [t for t in nexts if not is_robot_trial(t)]  # one trial at a time on an arm
        for trial in nexts:
            trial.status = TrialStatus.QUEUED
        if nexts:
            db.commit()

    def _reap(self, db: Session) -> None:
        for trial_id, worker in list(self.workers.items()):
            # the exit code before the row: a worker commits its trial's end before it
            # exits, so a row read after an exit was seen is final (a row read first may
            # predate a "done" committed just before the exit: the trial would be run
            # again as if it had crashed)
            code = worker.process.exitcode
            trial = db.get(Trial, trial_id, populate_existing=True)
            owned = trial is not None and trial.worker_token == worker.token
            if code is None:
                # a done trial's worker may still run its final evaluation (run_trial)
                if not owned or trial.status not in (TrialStatus.RUNNING, TrialStatus.DONE):
                    self._kill(worker)
                    del self.workers[trial_id]
                elif trial.status != TrialStatus.RUNNING:
                    pass
                elif self._idle(db, trial, worker):
                    # the participant left: free the slot; their next visit resumes the trial
                    self._pause(trial, worker, TrialStatus.PAUSED, "its participant is away")
                elif self._unanswered(db, trial, worker):
                    # the page may be open: the participant's key resumes it (flow.resume)
                    self._pause(
                        trial,
                        worker,
                        TrialStatus.IDLE,
                        f"query {worker.waiting[0]} unanswered for "
                        f"{self.settings.query_idle_s:g} s",
                    )
                elif self._stalled(db, trial, worker):
                    self._kill(worker)
                    del self.workers[trial_id]
                    self._restart(
                        trial, f"worker made no progress for {self.settings.worker_stall_s:g} s"
                    )
                continue
            worker.process.close()
            del self.workers[trial_id]
            if owned and trial.status == TrialStatus.RUNNING:
                self._restart(trial, f"worker exited ({code})")

    def _restart(self, trial: Trial, why: str) -> None:
        """Queue a trial whose worker is gone again (it resumes from its checkpoint), or
        mark it failed after ``worker_max_restarts``."""
        trial.restarts += 1
        trial.worker_token = None
        if trial.restarts > self.settings.worker_max_restarts:
            trial.status = TrialStatus.FAILED
            log.error("trial %s failed after %s restarts (%s)", trial.id, trial.restarts - 1, why)
        else:
            trial.status = TrialStatus.QUEUED
            log.warning("trial %s: %s; restarting from its checkpoint", trial.id, why)

    def _pause(self, trial: Trial, worker: _Worker, status: str, why: str) -> None:
        """Stop a worker that waits on its participant and leave its trial ``status``."""
        self._kill(worker)
        del self.workers[trial.id]
        trial.status = status
        trial.worker_token = None
        log.info("trial %s (participant %s) paused: %s", trial.id, trial.participant_id, why)

    def _unanswered(self, db: Session, trial: Trial, worker: _Worker) -> bool:
        """Whether the participant on the trial has left its query unanswered for
        ``query_idle_s`` (counted from when this worker was first seen waiting on it with
        its participant on the trial: a trial started ahead waits for them without it)."""
        query_id = db.scalar(
            select(Query.id)
            .outerjoin(Response)
            .where(Query.trial_id == trial.id, Response.id.is_(None))
            .order_by(Query.seq)
            .limit(1)
        )
        if query_id is None or not is_current(trial):
            worker.waiting = None
            return False
        now = time.monotonic()
        if worker.waiting is None or worker.waiting[0] != query_id:
            worker.waiting = (query_id, now)
        return now - worker.waiting[1] >= self.settings.query_idle_s

    def _stalled(self, db: Session, trial: Trial, worker: _Worker) -> bool:
        """Whether a worker that does not wait on an answer has shown no progress for
        ``worker_stall_s`` since its start: no step or query (``trial.heartbeat_at``, which
        its start sets too), no answer it was given. Its start counts from its first write
        (``worker_node``, cleared when it is spawned): how long a new process takes to get
        there depends on the machine's load, not on the worker."""
        limit = self.settings.worker_stall_s
        if worker.waiting is not None or trial.worker_node is None:
            return False
        cutoff = utcnow() - timedelta(seconds=limit)
        if (as_utc(trial.heartbeat_at) or cutoff) > cutoff:
            return False
        if (
            db.scalar(
                select(Query.id)
                .outerjoin(Response)
                .where(Query.trial_id == trial.id, Response.id.is_(None))
                .limit(1)
            )
            is not None
        ):
            return False  # a query waits for its participant (stored since the look above)
        answered = as_utc(
            db.scalar(
                select(func.max(Response.answered_at)).join(Query).where(Query.trial_id == trial.id)
            )
        )
        return answered is None or answered <= cutoff

    def _start_evaluations(self, db: Session) -> None:
        """Run again the final evaluation of a done trial whose worker died before storing
        it (killed, crashed, or the server stopped while it ran: ``evaluation_pending`` is
        still set and no worker of this process has the trial). One at a time, from the
        trial's final checkpoint (``run_trial.evaluate_again``); each try counts as a
        restart, and after ``worker_max_restarts`` the evaluation is given up (metrics
        left empty)."""
        self._rerunning &= set(self.workers)
        if self._rerunning:
            return  # one at a time
        query = select(Trial).where(
            Trial.status == TrialStatus.DONE, Trial.evaluation_pending.is_(True)
        )
        for trial in db.scalars(query.order_by(Trial.id)):
            if trial.id in self.workers:
                continue
            if trial.restarts >= self.settings.worker_max_restarts:
                trial.evaluation_pending = False
                db.commit()
                log.error("trial %s: its final evaluation was given up", trial.id)
                continue
            trial.restarts += 1
            trial.worker_token = secrets.token_hex(16)
            db.commit()
            self.workers[trial.id] = self._spawn(trial.id, trial.worker_token)
            self._rerunning.add(trial.id)
            log.warning("trial %s: running its final evaluation again", trial.id)
            return

    def robot_holder(self, db: Session) -> int | None:
        """The participant who holds the robot arm now (None: the arm is free).

        A participant holds it while one of their real-task trials has a worker, and from
        the end of such a trial (for up to ``idle_pause_s``) until their next trial has
        run: on the "trial done" screen and once they pressed Continue, while that trial
        waits for its worker. So a participant's trials run on the arm one after another
        instead of interleaving with the next participant's. The rule reads no
        participant's position, only trial rows, so a tick whose reads straddle a
        Continue (the queue read before it, this after it) gets the same holder.
        Logged at INFO whenever it changes.
        """
        holder, why = self._arm_holder(db)
        if (holder, why) != self._holder_said:
            self._holder_said = (holder, why)
            log.info("robot arm: %s", why)
        return holder

    def _arm_holder(self, db: Session) -> tuple[int | None, str]:
        """(the holder, why) for :meth:`robot_holder`."""
        for trial_id in self.workers:
            trial = db.get(Trial, trial_id)
            if trial is not None and is_robot_trial(trial):
                return trial.participant_id, (
                    f"held by participant {trial.participant_id}: trial {trial_id}'s worker runs"
                )
        cutoff = utcnow() - timedelta(seconds=self.settings.idle_pause_s)
        done = select(Trial).where(Trial.status == TrialStatus.DONE)
        for trial in db.scalars(done.order_by(Trial.finished_at.desc(), Trial.id.desc())):
            if (as_utc(trial.finished_at) or cutoff) <= cutoff or not is_robot_trial(trial):
                continue
            person = trial.participant
            if person.phase != Phase.TRIAL or trial.position + 1 >= len(person.trials):
                continue
            following = person.trials[trial.position + 1]
            # still to run: not reached yet, started ahead, or reached and waiting for its
            # worker (a trial paused as idle has given the arm up)
            if following.status in (TrialStatus.PENDING, TrialStatus.QUEUED, TrialStatus.PAUSED):
                return person.id, (
                    f"held by participant {person.id} between trials: trial {trial.id} done, "
                    f"trial {following.id} ({following.status}) next"
                )
        return None, "free"

    def _say_arm(self, trial: Trial, decision: str) -> None:
        """Log a decision about a queued trial on the arm at INFO when it changed."""
        if self._arm_said.get(trial.id) != decision:
            self._arm_said[trial.id] = decision
            log.info(
                "robot arm: trial %s (participant %s) %s", trial.id, trial.participant_id, decision
            )

    def _start_queued(self, db: Session) -> None:
        free = self.executor.capacity(len(self.workers)) - len(self.workers)
        if self.executor.name == "local":
            # a done trial's worker running its final evaluation (niced far below the
            # others, run_trial.evaluate_after_done) does not keep the next trial waiting;
            # a Ray actor keeps its CPU reserved until it exits, so there it still counts
            free += sum(
                1
                for trial_id in self.workers
                if (t := db.get(Trial, trial_id)) is not None and t.status == TrialStatus.DONE
            )
        waiting = db.scalar(
            select(func.count())
            .select_from(Trial)
            .join(Participant, Participant.id == Trial.participant_id)
            .where(Trial.status == TrialStatus.QUEUED, _on_it())
        )
        if waiting > free:
            free += self._preempt(db, waiting - free)
        if free <= 0:
            return
        # trials their participants are on first (flow.prestart starts others ahead); among
        # them those already under way (a restart after a crash or a lost node, a return
        # from a pause), then in the order they were made
        ahead = case((_on_it(), 0), else_=1)
        queued = db.scalars(
            select(Trial)
            .join(Participant, Participant.id == Trial.participant_id)
            .where(Trial.status == TrialStatus.QUEUED)
            .order_by(ahead, Trial.started_at.is_(None), Trial.id)
        ).all()
        # the arm is held by a participant, or held still by the experimenter's STOP
        holder = self.robot_holder(db) if any(is_robot_trial(t) for t in queued) else None
        stopped = robot.is_stopped(self.settings)
        # an arm runs one trial at a time, whoever's: not a second one beside a running one
        on_arm = next(
            (
                trial_id
                for trial_id in self.workers
                if (t := db.get(Trial, trial_id)) is not None and is_robot_trial(t)
            ),
            None,
        )
        for trial in queued:
            if free <= 0:
                break
            if is_robot_trial(trial):
                # one trial per robot: the others wait for the lease
                if stopped:
                    self._say_arm(trial, "waits: the experimenter's STOP holds the arm")
                    continue
                if on_arm is not None:
                    self._say_arm(trial, f"waits: trial {on_arm} is on the arm")
                    continue
                if holder is not None and holder != trial.participant_id:
                    self._say_arm(trial, f"waits: participant {holder} holds the arm")
                    continue
                on_arm = trial.id
                self._say_arm(trial, "starts on the arm")
            free -= 1
            token = secrets.token_hex(16)
            trial.status = TrialStatus.RUNNING
            trial.worker_token = token
            trial.worker_node = None  # the worker says where it runs when it starts
            db.commit()
            self.workers[trial.id] = self._spawn(trial.id, token)
        self._arm_said = {k: v for k, v in self._arm_said.items() if k in {t.id for t in queued}}

    def _preempt(self, db: Session, wanted: int) -> int:
        """Stop up to ``wanted`` workers of trials started ahead of their participants
        (``flow.prestart``), so that trials people are on get their slots; such a trial is
        "paused" and queued again when its participant reaches it. How many were stopped."""
        stopped = 0
        for trial_id, worker in list(self.workers.items()):
            if stopped >= wanted:
                break
            trial = db.get(Trial, trial_id, populate_existing=True)
            if trial is None or trial.status != TrialStatus.RUNNING or is_current(trial):
                continue
            self._kill(worker)
            del self.workers[trial_id]
            trial.status = TrialStatus.PAUSED
            trial.worker_token = None
            stopped += 1
            log.info("trial %s (started ahead) paused: a participant waits for a slot", trial_id)
        if stopped:
            db.commit()
        return stopped

    def _spawn(self, trial_id: int, token: str) -> _Worker:
        if self.executor.name == "ray":
            handle = self.executor.spawn(trial_id, token, self.settings)
            self.executor.consume()
            log.info("trial %s: Ray actor started", trial_id)
            return _Worker(process=handle, token=token)
        logs = self.settings.data_dir / "logs"
        logs.mkdir(parents=True, exist_ok=True)
        process = self._ctx.Process(
            target=process_entry,
            args=(trial_id, token, self.settings, str(logs / f"trial-{trial_id}.log")),
            name=f"trial-{trial_id}",
            daemon=False,
        )
        self._ensure_fork_server()
        process.start()
        self._renice(process.pid)
        log.info("trial %s: worker pid %s", trial_id, process.pid)
        return _Worker(process=ProcessHandle(process), token=token)

    def warm_up(self) -> None:
        """Start the fork server now (it imports the learner stack once, in the background)."""
        self._ensure_fork_server()
        process = self._ctx.Process(target=_noop, name="warm-up")
        process.start()
        process.join()

    def _ensure_fork_server(self) -> None:
        """Start the fork server if it is not running (``serve`` may have started it early)."""
        fork_server.ensure_running(self.worker_priority)

    def _renice(self, pid: int | None) -> None:
        """Give a worker exactly the workers' niceness (whatever its fork server's).

        Every thread of it: on Linux a niceness belongs to a thread, and a thread takes its
        creator's when it starts (the renderer's threads, Mesa's llvmpipe, included).
        """
        if pid is None:
            return
        nice = self.worker_priority
        try:
            threads = [int(t) for t in os.listdir(f"/proc/{pid}/task")]
        except OSError:  # not Linux, or gone
            threads = [pid]
        for tid in threads:
            try:
                os.setpriority(os.PRIO_PROCESS, tid, nice)
            except ProcessLookupError:  # the thread ended meanwhile
                continue
            except OSError as exc:  # e.g. lowering a niceness needs CAP_SYS_NICE
                log.warning("worker %s: cannot set niceness %s (%s)", pid, nice, exc)
                return

    @staticmethod
    def _kill(worker: _Worker) -> None:
        worker.process.stop()


def _on_it():  # noqa: ANN202 (a SQL condition)
    """A trial's participant is on it (not a trial started ahead; ``flow.is_current``)."""
    return and_(Participant.phase == Phase.TRIAL, Participant.current_position == Trial.position)


def computing_trials(db: Session, waiting_counts: bool = False) -> int:
    """Trials that use a core now: queued (their worker is about to start), or running
    without a query that waits for the participant's answer (``_prestart_early``);
    ``waiting_counts``: running ones waiting on an answer too."""
    waits_on_answer = (
        select(Query.id)
        .outerjoin(Response, Response.query_id == Query.id)
        .where(Query.trial_id == Trial.id, Response.id.is_(None))
        .exists()
    )
    return int(
        db.scalar(
            select(func.count())
            .select_from(Trial)
            .where(
                (Trial.status == TrialStatus.QUEUED)
                | (
                    (Trial.status == TrialStatus.RUNNING)
                    if waiting_counts
                    else ((Trial.status == TrialStatus.RUNNING) & ~waits_on_answer)
                )
            )
        )
        or 0
    )


def is_robot_trial(trial: Trial) -> bool:
    """Whether a trial moves the robot arm: an evaluative trial of a real task.

    A preference trial of a real task only shows clips of the pool collected on the arm
    beforehand (``learners.preference.robot_pool``): it does not hold the arm.
    """
    from sim.catalog import ALL_TASKS

    study = trial.participant.study
    entry = ALL_TASKS.get(study.task)
    return bool(entry is not None and entry.real and guidance.get(study.guidance).acts_in_task)


def _noop() -> None:
    """Nothing: forking it makes the fork server start."""

"""The web teacher: a learner's query becomes a stored query with its clip, answered in a browser.

``ask(query)`` takes any guidance type's query (``learners.teacher.GuidanceQuery``): it
stores it (its ``kind``, step, abstract state, ``record()`` and one rendered H.264 clip
per snapshot sequence in ``clips``), blocks, polling the database, until the participant's
answer is committed, and returns it once it is one of the query's ``answers``
(``evaluate`` / ``compare`` ask through it). What the type's page shows and which keys
commit which answer is the type's (``app.guidance``). Queries are numbered
per trial (``seq``); when a crashed or interrupted trial is run again, a query whose
number already has an answer is answered from the database at once (never asked
again), and an unanswered one is reused as it was, so the participant sees the same
query id and clip.

On Ray (``app.workers.executor``) the answer is not polled for: the web process that
committed it calls the trial's actor, which puts it in the teacher's ``inbox``; the
database is re-read only every few seconds, as a safety net (an answer committed while
the actor was being replaced). Its clips also go into the database (``clip_sink``), for
a web server on another machine.

With a catch plan (``catch``, :mod:`app.workers.catch`), some queries are preceded by a
known-answer catch query, stored and answered like any other (``Query.catch``) but never
returned to the learner; the learner's query ``n`` then has ``seq = n + catches before
it``, the same after a restart. Every clip's SHA-256 is stored with its query.

While it waits, the trial's look-ahead (``look_ahead``) prepares the next query for
each answer: a preference trial's (:mod:`app.workers.look_ahead`) learns both answers and
draws the next pair's clips; an evaluative trial's (:mod:`app.workers.branch_ahead`) runs
the learner's next steps for each answer and draws the next clip. A clip it has ready is
moved into place instead of drawn, and the rest is dropped. It works in pieces (a few
milliseconds, or one learner step) between the answer checks.
"""

from __future__ import annotations

import logging
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from app import guidance
from app.contracts.spec import ClipRenderer
from app.core.errors import Invalid
from app.core.version import sha256_of
from app.models import Query, Trial, as_utc, utcnow
from app.services import next_query
from app.status import TrialStatus
from app.workers.clip_cache import ClipCache, clip_cache_for, clip_folder
from app.workers.clips import write_clip
from learners.teacher import AskingTeacher, GuidanceQuery, TeacherError

log = logging.getLogger("dualguide.worker")

# How often a waiting worker asks SQLite whether anything was committed (a cheap pragma on
# one connection); the answer itself is read only then, or every ``poll_s``.
WATCH_S = 0.01


class CommitWatch:
    """Whether another connection has committed since the last look: SQLite's data_version.

    ``PRAGMA data_version`` on one kept connection changes when any other connection, in any
    process, has committed. A worker waiting for an answer asks it every ``WATCH_S``
    (about 40 microseconds) and reads the answer only when it changed, so an answer is
    picked up about 5 ms after its commit on average instead of half of ``poll_s`` (25 ms),
    without reading the database more often. Other databases have no such pragma: there the
    worker polls every ``poll_s`` as before.
    """

    def __init__(self, engine: Any) -> None:
        from app.db import DataVersion, poll_engine

        # on one connection of its own (StaticPool)
        self._versions = DataVersion(poll_engine(engine))
        self.broken = False  # a look failed: the worker goes back to polling every poll_s

    @classmethod
    def of(cls, sessions: Any) -> CommitWatch | None:
        engine = getattr(sessions, "kw", {}).get("bind")
        if engine is None or engine.dialect.name != "sqlite":
            return None
        return cls(engine)

    def changed(self) -> bool:
        """True when something was committed elsewhere since the last call (and the first time)."""
        try:
            return self._versions.changed()
        except Exception:  # noqa: BLE001 (a busy or closed database: read the answer anyway)
            self.broken = True
            return True


class LeaseLost(TeacherError):
    """This worker no longer owns its trial (withdrawn, or a new server took over)."""


class RobotStopped(TeacherError):
    """The experimenter's STOP: the arm holds, and this trial pauses while a query waits."""


class WebTeacher(AskingTeacher):
    """A :class:`learners.teacher.Teacher` whose answers come from a participant's browser.

    sessions: database sessions (the worker's own engine).
    trial_id, worker_token: the trial and this worker's lease on it.
    clips_dir: the data folder's clip directory; files go to ``<trial_id>/<seq>-a.mp4``.
    renderer: turns snapshots into frames; or a callable returning one, called on the
        first query only (a trial that never asks builds no renderer).
    max_frames: a clip shows at most the last ``max_frames`` snapshots.
    poll_s: how often to look for the answer.
    on_ask: called with the query number before blocking (checkpoint hook).
    inbox: answers delivered by call (``AnswerInbox``); None: poll the database.
    clip_sink: ``clip_sink(db, rel_path, file)`` stores a new clip beside its query row,
        in the same transaction (None: the clips folder is all).
    clip_cache: keep preference clips by content for every trial on the machine
        (:mod:`app.workers.clip_cache`): a folder, True for the default one, or None (off).
    clip_cache_salt: the renderer's cache salt, known without building it (the factory's
        ``clip_cache_salt``); None: read from the renderer (which builds it).
    """

    def __init__(
        self,
        sessions: sessionmaker[Session],
        trial_id: int,
        worker_token: str,
        clips_dir: Path,
        renderer: ClipRenderer | Callable[[], ClipRenderer],
        max_frames: int = 25,
        poll_s: float = 0.1,
        on_ask: Callable[[int], None] | None = None,
        inbox: Any = None,
        clip_sink: Callable[[Session, str, Path], None] | None = None,
        clip_cache: Path | bool | None = None,
        clip_cache_salt: str | None = None,
    ) -> None:
        self.sessions = sessions
        self.trial_id = trial_id
        self.worker_token = worker_token
        self.clips_dir = clips_dir
        self._renderer = renderer
        self.max_frames = max_frames
        self.poll_s = poll_s
        self.on_ask = on_ask
        self.inbox = inbox
        self.clip_sink = clip_sink
        self.asked = 0
        self._parent = os.getppid()
        self.look_ahead: Any = None  # a LookAhead (preference trials), set by the worker
        self.catch: Any = None  # a CatchPlan (studies with catch queries), set by the worker
        self._catch_ready: dict[int, tuple[Any, list[Path]]] = {}  # drawn while waiting
        # set by the worker of a real-task trial: the STOP latch was seen (run_trial)
        self.robot_stopped: Any = None
        self._clip_cache_dir = clip_cache
        self._clip_cache_salt = clip_cache_salt
        self._clip_cache: Any = None
        self._clip_cache_made = False
        self._watch: Any = False  # the CommitWatch, made on the first wait
        self._drawing_failed = False
        self._left: set[int] = set()  # answers whose next query is on disk (this wait)
        self._leaving_failed = False

    @property
    def clip_cache(self) -> Any:
        """The machine's :class:`~app.workers.clip_cache.ClipCache` for this renderer, or None."""
        if not self._clip_cache_made:
            self._clip_cache_made = True
            if self._clip_cache_dir:
                folder = None if self._clip_cache_dir is True else Path(self._clip_cache_dir)
                if self._clip_cache_salt:  # (no renderer is built for a cached clip)
                    self._clip_cache = ClipCache(clip_folder(folder), self._clip_cache_salt)
                else:
                    self._clip_cache = clip_cache_for(self.renderer, folder)
        return self._clip_cache

    @property
    def renderer(self) -> ClipRenderer:
        """The clip renderer (built on first use when given as a factory)."""
        if callable(self._renderer) and not hasattr(self._renderer, "frames"):
            self._renderer = self._renderer()
        return self._renderer

    def moment_recorded(self, snapshot: Any) -> None:
        """A moment the next evaluative clip will show (``FeedbackEnv``): draw it now.

        The render-ahead renderer draws it in a background thread while the learner takes
        its next steps (``RenderAhead.draw_soon``); a plain renderer draws at the query.
        """
        if self._drawing_failed:
            return
        try:
            draw = getattr(self.renderer, "draw_soon", None)
            if draw is not None:
                draw(snapshot, keep=self.max_frames)
        except Exception:  # noqa: BLE001 (drawing ahead is an optimisation: the query draws)
            self._drawing_failed = True
            log.exception(
                "trial %s: drawing clip frames ahead failed; drawn at the query", self.trial_id
            )

    def ask(self, query: GuidanceQuery) -> int:
        """Show the query's clips, wait for the participant's key: its answer.

        TeacherError for a query of a type the server does not know, with more clips than
        its type's page shows, or answered with an answer the query does not allow.
        """
        try:
            kind = guidance.get(query.kind)
        except Invalid as exc:
            raise TeacherError(f"trial {self.trial_id}: {exc.message}") from None
        clips = [list(c) for c in query.clips]
        if not 1 <= len(clips) <= kind.clips:
            raise TeacherError(
                f"a {kind.name} query shows 1 to {kind.clips} clips, this one {len(clips)}"
            )
        answer = self._ask(
            kind=kind,
            step=int(query.step),
            abstract_state=_bools(query.abstract_state),
            info=_jsonable(query.record()),
            clips=clips,
            stops_at_step=query.stops_at_step,
        )
        if answer not in query.answers:
            raise TeacherError(
                f"trial {self.trial_id}: answer {answer!r} to a {kind.name} query is none of "
                f"{', '.join(map(str, query.answers))}"
            )
        return answer

    def check_lease(self, session: Session | None = None) -> None:
        """Raise LeaseLost unless this worker still owns a running trial."""
        if os.getppid() != self._parent:
            raise LeaseLost("the server that started this worker has gone")
        own = session or self.sessions()
        try:
            trial = own.get(Trial, self.trial_id, populate_existing=True)
            if (
                trial is None
                or trial.status != TrialStatus.RUNNING
                or trial.worker_token != self.worker_token
            ):
                raise LeaseLost(f"trial {self.trial_id} is no longer run by this worker")
        finally:
            if session is None:
                own.close()

    def _ask(
        self,
        kind: guidance.GuidanceType,
        step: int,
        abstract_state: list[int] | None,
        info: dict[str, Any],
        clips: list[list[Any]],
        stops_at_step: bool = False,
    ) -> int:
        n = self.asked
        self.asked += 1
        seq = n
        if self.catch is not None:
            seq += self.catch.before(n)
            if self.catch.due(n):
                self._ask_catch(n, seq, kind, step, stops_at_step)
                seq += 1
        with self.sessions() as db:
            self.check_lease(db)
            row = db.scalar(select(Query).where(Query.trial_id == self.trial_id, Query.seq == seq))
            if row is None:
                row = self._store(db, seq, kind, step, abstract_state, info, clips, stops_at_step)
                first = next_query.clip_name(self.trial_id, 0, None)
                if seq == 0 and row.clip_path != first:  # (a first query made ahead was not
                    # used: nor are its answers' next queries; app.workers.first_query)
                    next_query.tidy(self.clips_dir, self.trial_id, 1, {row.clip_path})
            else:  # stored by a crashed run, or from a candidate (app.services.next_query)
                mine = (kind.name, step, abstract_state, info)
                if (row.kind, row.step, row.abstract_state, row.info) != mine:
                    log.error(
                        "trial %s: stored query %s (%s at step %s) is not the one the learner "
                        "asks (%s at step %s); its answer is taken for the learner's",
                        self.trial_id, seq, row.kind, row.step, kind.name, step,
                    )  # fmt: skip
                if self.look_ahead is not None:
                    self.look_ahead.discard()
            next_query.tidy(self.clips_dir, self.trial_id, seq, {row.clip_path, row.clip_path_b})
            if row.response is not None:
                return row.response.answer
            query_id = row.id
        if self.on_ask is not None:
            self.on_ask(seq)
        self._left.clear()
        return self._wait(query_id, seq=seq)

    def _ask_catch(
        self, n: int, seq: int, kind: guidance.GuidanceType, step: int, stops_at_step: bool
    ) -> None:
        """Ask the catch query before the learner's query ``n``; its answer stays here.

        Stored at the step the robot stopped at for query ``n``; the progress the page
        shows moves on as for a query of the learner's own (``_store``).
        """
        with self.sessions() as db:
            self.check_lease(db)
            row = db.scalar(select(Query).where(Query.trial_id == self.trial_id, Query.seq == seq))
            if row is not None and row.response is not None:
                return
            if row is None:
                made, files = self._catch_ready.pop(n, None) or (self.catch.query(n), None)
                row = self._store(
                    db,
                    seq,
                    kind,
                    step,
                    made.abstract_state,
                    _jsonable(made.info),
                    made.clips,
                    stops_at_step=stops_at_step,
                    expected=made.expected,
                    files=files,
                )
            query_id = row.id
        self._wait(query_id, look_ahead=False)

    def _store(
        self,
        db: Session,
        seq: int,
        kind: guidance.GuidanceType,
        step: int,
        abstract_state: list[int] | None,
        info: dict[str, Any],
        clips: list[list[Any]],
        stops_at_step: bool,
        expected: int | None = None,
        files: list[Path] | None = None,
    ) -> Query:
        paths = []
        ahead = self.look_ahead if expected is None else None  # (a catch query: never ahead)
        for i, (which, snapshots) in enumerate(zip("ab", clips, strict=False)):
            rel = f"{self.trial_id}/{seq:05d}-{which}.mp4"
            moments = list(snapshots)[-self.max_frames :]
            ready = ahead.take(moments) if ahead is not None else None
            if files is not None:  # a catch query's clips, drawn while the person watched
                ready = files[i]
            if ready is not None:  # made while the person watched the previous query
                (self.clips_dir / rel).parent.mkdir(parents=True, exist_ok=True)
                os.replace(ready, self.clips_dir / rel)
            else:
                self._draw(kind, moments, rel)
            paths.append(rel)
            if self.clip_sink is not None:
                self.clip_sink(db, rel, self.clips_dir / rel)
        if ahead is not None:
            ahead.discard()  # the other answer's clips
        hashes = [sha256_of(self.clips_dir / rel) for rel in paths]
        row = Query(
            trial_id=self.trial_id,
            seq=seq,
            kind=kind.name,
            step=step,
            abstract_state=abstract_state,
            info=info,
            **Query.clip_columns(paths, hashes),
            catch=expected is not None,
            expected_answer=expected,
        )
        trial = db.get(Trial, self.trial_id)  # (before the add: no flush of the row here)
        db.add(row)
        if trial is not None and expected is None:
            trial.latest_clip = paths[0]
            trial.heartbeat_at = utcnow()
        if trial is not None and stops_at_step:  # the robot stopped here: progress shows where
            # (a catch query: halfway from the progress shown to the learner's query after
            # it, so the two do not show the same step, which no two learner queries do)
            shown = step if expected is None else (trial.steps_done + step) // 2
            trial.steps_done = max(trial.steps_done, shown)
        try:
            db.commit()
        except IntegrityError:  # stored meanwhile (an earlier run, or the answer's candidate)
            db.rollback()
            row = db.scalar(select(Query).where(Query.trial_id == self.trial_id, Query.seq == seq))
            for rel in set(paths) - {row.clip_path, row.clip_path_b}:
                (self.clips_dir / rel).unlink(missing_ok=True)  # drawn for nothing
        return row

    def _draw(self, kind: guidance.GuidanceType, moments: list[Any], rel: str) -> None:
        """Draw the clip of ``moments`` to ``rel`` (the machine's clip cache's copy if it has one)."""
        cache = self.clip_cache if kind.caches_clips else None
        if cache is None or not cache.copy_to(moments, self.clips_dir / rel):
            frames = self.renderer.frames(moments)
            write_clip(frames, self.clips_dir / rel, self.renderer.fps)
            if cache is not None:
                cache.store(moments, self.clips_dir / rel)

    def _wait(self, query_id: int, look_ahead: bool = True, seq: int | None = None) -> int:
        """Wait until the answer is committed (polled, or delivered); stop if the lease is lost.

        look_ahead=False (a catch query): the look-ahead prepares the learner's next query,
        which a catch answer does not decide, so it does not run meanwhile. ``seq``: the
        query's number, for the next queries the look-ahead has ready (``_leave_next``).
        """
        checks, read_at = 0, 0.0
        prepared = not look_ahead
        watch = self._commit_watch() if self.inbox is None else None
        while True:
            if self.robot_stopped is not None and self.robot_stopped.is_set():
                # the arm already holds (the watcher stopped it); the trial pauses now,
                # not after the answer and one more step
                raise RobotStopped("the experimenter stopped the robot during a query")
            inbox = self.inbox
            if inbox is not None:
                answer = inbox.take(query_id)
                if answer is not None:
                    return self._answered(answer, look_ahead)
                due = time.monotonic() - read_at >= inbox.recheck_s
            else:  # every poll_s, and on SQLite also as soon as anything was committed
                if watch is not None and watch.broken:
                    watch = self._watch = None  # polled every poll_s from now on
                due = time.monotonic() - read_at >= self.poll_s or (
                    watch is not None and watch.changed()
                )
            if due:
                read_at = time.monotonic()
                with self.sessions() as db:
                    row = db.get(Query, query_id)
                    if row is not None and row.response is not None:
                        return self._answered(row.response.answer, look_ahead)
                    if row is not None and row.shown_at is not None and look_ahead:
                        self._seen(row.shown_at)
                    checks += 1
                    if inbox is not None or checks % 10 == 0:
                        self.check_lease(db)
            if not prepared:  # a catch query due next is drawn now, not after the answer
                prepared = True
                self._prepare_catch()
                continue
            pause = self.poll_s if watch is None else min(self.poll_s, WATCH_S)
            left = pause
            if look_ahead and self.look_ahead is not None:  # the next query, for each answer
                left = self.look_ahead.work(pause)
                if seq is not None:
                    self._leave_next(seq)
            idle = getattr(self._renderer, "idle", None)  # render ahead while the person watches
            if idle is not None:
                idle(left)
            elif left > 0 and inbox is not None:
                inbox.wait(query_id, left)
            elif left > 0:
                time.sleep(left)

    def _seen(self, shown_at: Any) -> None:
        """Tell the look-ahead since when its participant watches the query (``shown_at``:
        when their page first showed it), for the work it should not start meanwhile."""
        seen = getattr(self.look_ahead, "seen", None)
        if seen is not None:
            seen(max(0.0, (utcnow() - as_utc(shown_at)).total_seconds()))

    def _leave_next(self, seq: int) -> None:
        """Leave each next query the look-ahead has drawn on disk (:mod:`app.services.next_query`).

        For the web process to store the one the answer to query ``seq`` leads to, at the
        answer. Not for a catch query due next, nor with the clips kept in the database.
        """
        ready = getattr(self.look_ahead, "ready_next", None)
        if ready is None or self.clip_sink is not None or self._leaving_failed:
            return
        if self.catch is not None and self.catch.due(self.asked):
            return
        try:
            for answer, query, clips in ready():
                if answer in self._left:
                    continue
                self._left.add(answer)
                paths = []
                for which, clip in zip("ab", clips, strict=False):
                    rel = next_query.clip_name(self.trial_id, seq + 1, answer, which)
                    target = self.clips_dir / rel
                    target.unlink(missing_ok=True)
                    try:
                        os.link(clip, target)  # (the look-ahead may still move its own)
                    except OSError:
                        shutil.copyfile(clip, target)
                    paths.append(rel)
                row = {
                    "kind": query.kind,
                    "step": int(query.step),
                    "abstract_state": _bools(query.abstract_state),
                    "info": _jsonable(query.record()),
                    "stops_at_step": bool(query.stops_at_step),
                    "clips": paths,
                    "sha256": [sha256_of(self.clips_dir / rel) for rel in paths],
                }
                next_query.write(self.clips_dir, self.trial_id, seq + 1, answer, row)
        except Exception:  # noqa: BLE001 (an optimisation: the worker stores its queries anyway)
            self._leaving_failed = True
            log.exception("trial %s: leaving the next queries on disk failed", self.trial_id)

    def _answered(self, answer: int, look_ahead: bool) -> int:
        """The answer, once the look-ahead has finished its branch if it was computing it."""
        if look_ahead and self.look_ahead is not None:
            self.look_ahead.finish(answer)
        return answer

    def _commit_watch(self) -> CommitWatch | None:
        """The SQLite commit watch of this worker's database (built once), or None."""
        if self._watch is False:
            self._watch = CommitWatch.of(self.sessions)
        return self._watch

    def _prepare_catch(self) -> None:
        """Draw the catch query due before the learner's next query, if one is due."""
        n = self.asked
        if self.catch is None or not self.catch.due(n) or n in self._catch_ready:
            return
        with self.sessions() as db:  # (a restarted worker may find it stored already)
            seq = n + self.catch.before(n)
            if db.scalar(select(Query.id).where(Query.trial_id == self.trial_id, Query.seq == seq)):
                return
        made = self.catch.query(n)
        files = []
        for which, snapshots in zip("ab", made.clips, strict=False):
            path = self.clips_dir / str(self.trial_id) / "catch" / f"{n:05d}-{which}.mp4"
            path.parent.mkdir(parents=True, exist_ok=True)
            frames = self.renderer.frames(list(snapshots)[-self.max_frames :])
            write_clip(frames, path, self.renderer.fps)
            files.append(path)
        self._catch_ready[n] = (made, files)


def _bools(vector: Any) -> list[int] | None:
    if vector is None:
        return None
    return [int(bool(v)) for v in np.asarray(vector).ravel()]


def _jsonable(value: Any) -> Any:
    """``value`` with numpy types turned into plain JSON types (others as a short repr)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return repr(value)[:200]

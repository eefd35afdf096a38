"""Render-ahead for query clips: each moment is rendered once, and ahead, while the person watches.

A worker's web teacher renders a query's clip when the learner asks, and the
participant waits for it. ``RenderAhead`` wraps the worker's clip renderer to take
that work off the wait:

- a frame cache keyed by what a moment shows (:class:`MomentKeys`): its snapshot's
  content where the renderer draws the same frame from the same content (a simulated
  scene: its ``clip_cache_salt``), else the snapshot object itself. An evaluative clip
  starts with the moment the previous clip ended on, preference segments are fragments
  of the same pooled trajectories, and before an evaluative learner trains every
  answer's look-ahead branch takes the same steps as the learner would after any other
  answer (:mod:`app.workers.branch_ahead`): those frames are never rendered twice;
- drawing as moments are recorded (``draw_soon``): an evaluative clip shows the steps
  since the previous query, and each step's moment is handed over as the learner takes
  it; a background thread draws it while the learner goes on (MuJoCo's rendering leaves
  Python's lock free, so the learner's next steps run beside it on a second core), and
  the query's clip finds its frames drawn (while the server has a core to spare). Measured
  in a real browser (BENCHMARKS.md, browser wait): the slowest answers were those followed
  by several unasked steps, each a step and then a frame, one after the other;
- idle-time rendering: while the teacher waits for the participant's answer it calls
  ``idle(seconds)`` instead of sleeping, and the renderer draws queued moments then — in
  the worker's own thread, so the GL context never changes threads. Queued are the
  moments handed to ``prefetch`` and those a ``source`` yields: for a preference trial,
  the pool's trajectories (segments of the trajectories just shown first), so the next
  pair is mostly rendered before it is asked.

Idle-time rendering needs a free core: with more learners running on the server than
half its cores, the participant's idle time is another learner's busy time, and drawing
ahead would only slow that learner (measured: 4 preference participants on 2 cores
waited longer). ``spare`` tells whether the server has a core to spare; the worker's
version counts the running trials in the database (checked every 2 s).

The cache is bounded (``capacity`` frames, least recently used dropped first; a 320x240
frame is 230 KB, so the default 600 is about 140 MB per worker).
"""

from __future__ import annotations

import logging
import os
import shutil
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from app.contracts.spec import ClipRenderer, OffersMoments
from app.status import Phase, TrialStatus
from app.workers.clip_cache import moment_key, salt_of

log = logging.getLogger("dualguide.worker")


class MomentKeys:
    """The key of a moment's frame: its snapshot's content digest, or the object itself.

    by_content: the renderer draws the same frame from snapshots of the same content (a
        simulated scene; :func:`app.workers.clip_cache.salt_of`); otherwise, and for a
        snapshot that cannot be read as content, the key is the object's identity.
    capacity: digests remembered per snapshot object (computing one takes some tens of
        microseconds); each entry holds its snapshot, so an id is not reused meanwhile.

    Thread-safe (render-ahead's background thread asks too).
    """

    def __init__(self, by_content: bool, capacity: int = 4096) -> None:
        self.by_content = by_content
        self.capacity = capacity
        self._memo: OrderedDict[int, tuple[Any, Any]] = OrderedDict()
        self._lock = threading.Lock()

    def __call__(self, snapshot: Any) -> Any:
        if not self.by_content:
            return id(snapshot)
        with self._lock:
            hit = self._memo.get(id(snapshot))
            if hit is not None and hit[0] is snapshot:
                self._memo.move_to_end(id(snapshot))
                return hit[1]
        digest = moment_key(snapshot)
        key = digest if digest is not None else id(snapshot)  # (bytes never equal an int)
        with self._lock:
            self._memo[id(snapshot)] = (snapshot, key)
            while len(self._memo) > self.capacity:
                self._memo.popitem(last=False)
        return key

    @classmethod
    def of(cls, renderer: Any) -> MomentKeys:
        """The keys a renderer's frames go by (by content if it declares a cache salt)."""
        return cls(by_content=salt_of(renderer) is not None)


class SpareCoreGate:
    """Work done ahead only while the server has a core to spare, asked at most every 2 s.

    ``spare`` (e.g. :func:`spare_core`) answers whether there is one; None: always. A check
    that fails counts as "no spare core". Shared by render-ahead and the preference
    look-ahead (:mod:`app.workers.look_ahead`).
    """

    def _init_spare(self, spare: Callable[[], bool] | None) -> None:
        self._spare = spare
        self._spare_at, self._spare_ok = 0.0, True

    def _has_spare_core(self) -> bool:
        if self._spare is None:
            return True
        now = time.monotonic()
        if now - self._spare_at >= 2.0:
            self._spare_at = now
            try:
                self._spare_ok = bool(self._spare())
            except Exception:  # noqa: BLE001 (no answer: do no work ahead)
                self._spare_ok = False
        return self._spare_ok


class ClipsAhead(SpareCoreGate):
    """What both look-aheads share: the renderer (built on first use) and a clip's key."""

    _renderer: Any
    max_frames: int

    def _init_drawing(
        self,
        renderer: ClipRenderer | Callable[[], ClipRenderer],
        folder: Path,
        max_frames: int,
        spare: Callable[[], bool] | None,
    ) -> None:
        """Keep the renderer, the clip length and the spare-core test; empty ``folder``."""
        self._renderer = renderer
        self.folder = Path(folder)
        shutil.rmtree(self.folder, ignore_errors=True)  # a crashed worker's scratch
        self.folder.mkdir(parents=True, exist_ok=True)
        self.max_frames = max_frames
        self._init_spare(spare)

    @property
    def renderer(self) -> ClipRenderer:
        if callable(self._renderer) and not hasattr(self._renderer, "frames"):
            self._renderer = self._renderer()
        return self._renderer

    def key(self, snapshots: list[Any]) -> tuple[int, ...]:
        """What identifies a clip: the moments it shows (the snapshot objects themselves)."""
        return tuple(id(s) for s in list(snapshots)[-self.max_frames :])


class RenderAhead(SpareCoreGate):
    """A :class:`ClipRenderer` with a frame cache and rendering in the participant's idle time."""

    def __init__(
        self,
        inner: ClipRenderer,
        capacity: int = 600,
        spare: Callable[[], bool] | None = None,
    ) -> None:
        self.inner = inner
        self._init_spare(spare)
        self.moment_key = MomentKeys.of(inner)  # what the frame cache goes by
        self.fps = inner.fps
        self.capacity = capacity
        self._cache: OrderedDict[int, tuple[Any, np.ndarray]] = OrderedDict()
        self._queue: OrderedDict[int, Any] = OrderedDict()
        self._source: Iterator[Any] | None = None
        self.rendered = 0  # frames drawn (for the benchmark and tests)
        self.hits = 0  # frames served from the cache
        self.ahead = 0  # frames drawn in idle time
        self.soon = 0  # frames drawn by the background thread (draw_soon)
        self.failed = 0  # frames the background thread failed to draw (the first is logged)
        # one lock for the cache, the queue and the inner renderer: the worker's thread and
        # the draw_soon thread take turns (a renderer draws one frame at a time anyway)
        self._lock = threading.Lock()
        self._soon: deque[Any] = deque()
        self._soon_ready = threading.Condition(threading.Lock())
        self._thread: threading.Thread | None = None
        self._closed = False

    # -- the ClipRenderer interface --------------------------------------------------------
    def frames(self, snapshots: list[Any]) -> list[np.ndarray]:
        """One frame per snapshot; cached ones are not drawn again.

        A frame the draw_soon thread is drawing at the moment is waited for (one frame at
        most); the moments it has not reached yet are drawn here.
        """
        keys = [self.moment_key(s) for s in snapshots]
        with self._lock:
            have = {k: self._cache[k][1] for k in keys if k in self._cache}
            self.hits += sum(1 for k in keys if k in have)
            unique = list(
                {k: s for k, s in zip(keys, snapshots, strict=True) if k not in have}.items()
            )
            if unique:
                drawn = self.inner.frames([s for _, s in unique])
                for (key, snap), frame in zip(unique, drawn, strict=True):
                    have[key] = frame
                    self._store(key, snap, frame)
                self.rendered += len(unique)
            for key in have:
                if key in self._cache:
                    self._cache.move_to_end(key)
            return [have[k] for k in keys]

    def draw_soon(self, snapshot: Any, keep: int = 0) -> None:
        """Draw ``snapshot``'s frame now, in a background thread, for a clip asked soon.

        keep: at most this many moments wait (the oldest go first; a clip shows only its
        last ``clip_max_frames`` moments); 0: no limit.

        Only for a renderer that draws beside Python (``draws_beside``: MuJoCo's frames leave
        Python's lock free; Box2D's pygame frames would only take turns with the learner), and
        only while the server has a core to spare (``spare``, as for idle-time rendering):
        with every core busy the thread would only take turns with other learners (four
        participants on two cores waited a little longer with it), so the query draws them.
        """
        if not getattr(self.inner, "draws_beside", False) or not self._has_spare_core():
            return
        with self._soon_ready:
            if self._closed:
                return
            self._soon.append(snapshot)
            while keep and len(self._soon) > keep:
                self._soon.popleft()
            if self._thread is None:
                self._thread = threading.Thread(
                    target=self._draw_soon_loop, name="render-ahead", daemon=True
                )
                self._thread.start()
            self._soon_ready.notify()

    def _draw_soon_loop(self) -> None:
        while True:
            with self._soon_ready:
                while not self._soon and not self._closed:
                    self._soon_ready.wait()
                if self._closed:
                    return
                snap = self._soon.popleft()
            key = self.moment_key(snap)
            with self._lock:
                if key in self._cache:
                    continue
                try:
                    frame = self.inner.frames([snap])[0]
                except Exception:  # noqa: BLE001 (the asking thread draws it, and raises there)
                    if not self.failed:
                        log.exception("drawing a frame ahead failed; the query draws it")
                    self.failed += 1
                    continue
                self._store(key, snap, frame)
                self.rendered += 1
                self.soon += 1

    def close(self) -> None:
        """Stop the background thread (waits for the frame it is drawing)."""
        with self._soon_ready:
            self._closed = True
            self._soon.clear()
            self._soon_ready.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    # -- rendering ahead -------------------------------------------------------------------
    def prefetch(self, snapshots: Iterable[Any], first: bool = False) -> None:
        """Queue moments to draw in idle time (``first``: before everything queued)."""
        keyed = [(self.moment_key(s), s) for s in snapshots]
        with self._lock:
            for key, snap in keyed:
                if key in self._cache:
                    continue
                self._queue[key] = snap
                if first:
                    self._queue.move_to_end(key, last=False)

    def set_source(self, source: Callable[[], Iterable[Any]] | None) -> None:
        """A lazy supply of moments to draw when the queue is empty (e.g. a trajectory pool)."""
        self._source = iter(source()) if source is not None else None

    def idle(self, seconds: float, batch: int = 2) -> None:
        """Use ``seconds`` of waiting: draw queued moments, sleep the rest."""
        deadline = time.monotonic() + seconds
        while self._has_spare_core() and time.monotonic() < deadline:
            with self._lock:
                todo = self._next_batch(batch)
                if not todo:
                    break
                drawn = self.inner.frames([s for _, s in todo])
                for (key, snap), frame in zip(todo, drawn, strict=True):
                    self._store(key, snap, frame)
                self.rendered += len(todo)
                self.ahead += len(todo)
        left = deadline - time.monotonic()
        if left > 0:
            time.sleep(left)

    def _next_batch(self, n: int) -> list[tuple[Any, Any]]:
        """Up to ``n`` (key, snapshot) pairs not drawn yet: the queue's, then the source's."""
        out: list[tuple[Any, Any]] = []
        while len(out) < n and self._queue:
            key, snap = self._queue.popitem(last=False)
            if key not in self._cache:
                out.append((key, snap))
        while len(out) < n and self._source is not None and len(self._cache) < self.capacity:
            try:
                snap = next(self._source)
            except StopIteration:
                self._source = None
                break
            key = self.moment_key(snap)
            if key not in self._cache and all(key != k for k, _ in out):
                out.append((key, snap))
        return out

    def _store(self, key: Any, snap: Any, frame: np.ndarray) -> None:
        self._cache[key] = (snap, frame)
        self._cache.move_to_end(key)
        while len(self._cache) > self.capacity:
            self._cache.popitem(last=False)


def render_ahead(
    inner: ClipRenderer, learner: Any = None, sessions: Any = None, enabled: bool = True
) -> ClipRenderer:
    """The worker's renderer wrapped for render-ahead (drawing ``learner``'s moments when idle).

    ``enabled`` is the server setting ``render_ahead`` (``DUALGUIDE_RENDER_AHEAD=0``: the
    plain renderer, the "before" figures of ``bench/participant_wait.py``).
    """
    if not enabled:
        return inner
    ahead = RenderAhead(inner, spare=spare_core(sessions) if sessions is not None else None)
    ahead.set_source(moments_of(learner))
    return ahead


def spare_core(sessions: Any) -> Callable[[], bool]:
    """Whether this server's learners leave a core free: at most half the cores have a
    running trial that its participant is on.

    A trial started ahead (``app.services.flow.prestart``: its participant is still on the
    previous trial's result, or on the one before) is running too, but it only waits for
    its first answer: it is not counted. (Counting it, one participant with the next trial
    built ahead had no spare core on two cores, and drew nothing ahead.)
    """
    from sqlalchemy import func, select

    from app.models import Participant, Trial

    cores = os.cpu_count() or 1

    def spare() -> bool:
        with sessions() as db:
            running = db.scalar(
                select(func.count())
                .select_from(Trial)
                .join(Participant, Participant.id == Trial.participant_id)
                .where(
                    Trial.status == TrialStatus.RUNNING,
                    Participant.phase == Phase.TRIAL,
                    Trial.position == Participant.current_position,
                )
            )
        return int(running or 0) <= max(1, cores // 2)

    return spare


def moments_of(trial_learner: Any) -> Callable[[], Iterable[Any]] | None:
    """The recorded moments a trial learner offers (:class:`OffersMoments`), or None."""
    if not isinstance(trial_learner, OffersMoments):
        return None
    return trial_learner.moments

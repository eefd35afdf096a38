"""Look-ahead for preference queries: the next clips, made for both answers while the person watches.

A preference trial's wait after an answer is the learner's work (belief update by MH
sampling, DRPL's query choice) plus drawing and encoding the next pair's two clips.
While the web teacher waits for the answer to query t, :class:`LookAhead` does that
work ahead, for each possible answer, in small pieces between the teacher's answer
polls (the worker's own thread, so the GL context never changes threads):

1. the branches: both answers' at once (``PreferenceLearner.look_ahead_both_pieces``:
   each learns its answer on a copy and chooses query t+1; their MH chains run in
   lockstep on the same random numbers, one NumPy operation per step for both, about
   the cost of one chain), in pieces of about 5 ms (the chains pause every 100 steps),
   so that the teacher sees an answer committed meanwhile at once, not after a whole
   chain;
2. the two clips of each branch's next query, the likely answer's (the belief's
   P(first preferred)) first, drawn (two frames per piece, through the worker's renderer
   and so its frame cache) and encoded into ``<clips>/<trial>/ahead/``, or copied from
   the machine's clip cache. The other answer's are drawn only while the server has a
   core to spare (``spare``, as render-ahead's rule: at most half the cores run
   learners), since with more learners than that drawing them would be another
   participant's wait; otherwise only those the clip cache has are made ready (a copy).

Measured with four participants on two cores (``bench.capacity``, 3 runs each): with
the other answer's branch computed too and its clips from the cache, the answers waited
p95 0.23 s; with only the likely answer's branch computed, 0.31 s. The server's CPU per
answer went down (0.62 against 0.66 s): the other answer's chain costs little beside the
likely one's, and its next query is not computed after the answer.

When the answer arrives and its branch is being computed, the teacher finishes it first
(:meth:`LookAhead.finish`: only the rest of its chain; of chains run together, the rest
of both, then only the answer's query choice), and a branch of the other answer being
computed is dropped. The learner adopts the matching branch (the same query it would
have chosen; :mod:`learners.preference.learner`), and the web teacher moves the ready clip
files into place (:meth:`LookAhead.take`) instead of drawing them; what is not ready is
drawn then as before, from the frames already cached, so an unfinished look-ahead is
finished on the answer path, never redone. The other branch is dropped: its clip files
are deleted (:meth:`LookAhead.discard`), and nothing of it reaches the database (a
query row exists only for the query asked). Look-ahead keeps nothing that a crash could
lose: its files are scratch (the folder is emptied when a worker starts) and committed
answers and checkpoints are written exactly as without it.

The server setting ``look_ahead`` (``DUALGUIDE_LOOK_AHEAD``) "0" turns it off (the baseline
rows of ``bench/participant_wait.py``, "look-ahead off"); "both" also draws the other
answer's clips without a spare core.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from app.contracts.spec import ClipRenderer, LookAheadLearner, OffersBranches, OffersLookAhead
from app.workers.clips import write_clip
from app.workers.render_ahead import ClipsAhead
from learners.teacher import PreferenceQuery

FRAMES_PER_PIECE = 2  # ~30-60 ms of drawing between two answer polls
BOTH = -1  # ``LookAhead._computing`` while both answers' branches are being computed


class LookAhead(ClipsAhead):
    """Prepares the next preference query for both possible answers in the teacher's idle time.

    learner: a :class:`app.contracts.spec.LookAheadLearner` (a
        :class:`learners.preference.PreferenceLearner`).
    renderer: the worker's clip renderer, or a callable returning it (the web teacher's
        lazily built one).
    folder: scratch folder for ready clips (emptied now).
    max_frames: a clip shows the last ``max_frames`` moments (as the web teacher).
    spare: whether the server has a core to spare (checked every 2 s); None: always.
    cache: returns the machine's clip cache (:mod:`app.workers.clip_cache`) or None; a
        cached clip is ready at once, and a clip drawn here is stored in it.
    """

    def __init__(
        self,
        learner: LookAheadLearner,
        renderer: ClipRenderer | Callable[[], ClipRenderer],
        folder: Path,
        max_frames: int = 25,
        spare: Callable[[], bool] | None = None,
        cache: Callable[[], Any] | None = None,
    ) -> None:
        self.learner = learner
        self._cache = cache
        self._init_drawing(renderer, folder, max_frames, spare)
        self._k: int | None = None
        self._plan: Iterator[None] | None = None
        self._computing: int | None = None  # BOTH while the branches are in progress
        self._answered: int | None = None  # the answer, once ``finish`` was told it
        self._ready: dict[tuple[int, ...], Path] = {}
        self._next: dict[int, Any] = {}  # answer -> its branch (its next query chosen)
        self._made = 0
        self.branches = 0  # branches computed (for the benchmark and tests)
        self.clips = 0  # clips encoded ahead
        self.taken = 0  # ready clips used for a query

    # -- the web teacher's side ------------------------------------------------------------
    def work(self, seconds: float) -> float:
        """Do look-ahead pieces for up to ``seconds``; the seconds left unused."""
        deadline = time.monotonic() + seconds
        pending = self.learner.pending_index()
        if pending is None:
            return seconds
        if pending != self._k:  # a new query is being asked: plan for its answers
            self.discard()
            self._k, self._plan = pending, self._pieces(pending)
        while self._plan is not None and time.monotonic() < deadline:
            try:
                next(self._plan)
            except StopIteration:
                self._plan = None
        return max(0.0, deadline - time.monotonic())

    def finish(self, answer: int) -> None:
        """The answer came: finish its branch if it is being computed now (the rest of it).

        The learner then adopts it instead of learning the answer from the start; the
        branch's clips are not waited for (the teacher draws or copies what is not ready).
        """
        if self._k is None or self._k != self.learner.pending_index():
            return  # a plan for an earlier query (dropped at the next piece)
        self._answered = answer  # (both branches in progress: only this one's query chosen)
        while self._plan is not None and self._computing is not None:
            try:
                next(self._plan)
            except StopIteration:
                self._plan = None

    def take(self, snapshots: list[Any]) -> Path | None:
        """The ready clip file of these moments (the caller moves it), or None."""
        path = self._ready.pop(self.key(snapshots), None)
        if path is not None and path.exists():
            self.taken += 1
            return path
        return None

    def ready_next(self) -> Iterator[tuple[int, PreferenceQuery, list[Path]]]:
        """(answer, its next query, that query's two drawn clips) of each branch whose
        clips are drawn: the query the learner asks after that answer (``teacher.compare``
        asks ``PreferenceQuery(a, b)`` of the segments it chose)."""
        for answer, branch in list(self._next.items()):
            if branch.next_segments is None:
                continue
            paths = [
                self._ready.get(self.key(list(seg.snapshots or [])[-self.max_frames :]))
                for seg in branch.next_segments
            ]
            if all(path is not None and path.exists() for path in paths):
                yield answer, PreferenceQuery(*branch.next_segments), paths

    def discard(self) -> None:
        """Drop every ready clip (the branch not chosen) and the plan in progress."""
        for path in self._ready.values():
            try:
                path.unlink()
            except OSError:
                pass
        self._ready.clear()
        self._next.clear()
        self._k, self._plan, self._computing, self._answered = None, None, None, None

    # -- the work, in pieces ---------------------------------------------------------------
    def _pieces(self, k: int) -> Iterator[None]:
        p0 = self.learner.first_preferred_probability()
        order = (0, 1) if p0 is None or p0 >= 0.5 else (1, 0)
        self._computing = BOTH  # both answers' chains in lockstep (about one's cost)
        made = yield from self.learner.look_ahead_both_pieces(lambda: self._answered)
        self._computing = None
        self.branches += len(made)
        yield
        for answer in order:
            branch = made.get(answer)
            if branch is None or branch.next_segments is None:
                continue
            # the other answer's clips are drawn only with a core to spare (the clip cache's
            # are copied either way)
            draw = answer == order[0] or self._has_spare_core()
            for segment in branch.next_segments:
                yield from self._clip(k + 1, list(segment.snapshots or []), draw)
            self._next[answer] = branch

    def _clip(self, seq: int, snapshots: list[Any], draw: bool = True) -> Iterator[None]:
        """Make the clip of ``snapshots`` ready: from the clip cache, else drawn (if ``draw``)."""
        moments = snapshots[-self.max_frames :]
        key = self.key(moments)
        if key in self._ready:  # both branches chose this fragment: one file serves both
            return
        cache = self._cache() if self._cache is not None else None
        self._made += 1
        path = self.folder / f"{seq:05d}-{self._made}.mp4"
        if cache is not None and cache.copy_to(moments, path):  # drawn once before
            self._ready[key] = path
            yield
            return
        if not draw:
            return
        frames: list[np.ndarray] = []
        for i in range(0, len(moments), FRAMES_PER_PIECE):
            frames += self.renderer.frames(moments[i : i + FRAMES_PER_PIECE])
            yield
        write_clip(frames, path, self.renderer.fps)
        if cache is not None:
            cache.store(moments, path)
        self._ready[key] = path
        self.clips += 1
        yield


def look_ahead_for(
    trial_learner: Any,
    teacher: Any,
    folder: Path,
    spare: Callable[[], bool] | None = None,
    mode: str = "1",
) -> LookAhead | None:
    """The worker's look-ahead for a trial learner that offers it; None if off or not offered.

    ``mode`` is the server setting ``look_ahead``: "0" off; "both": every answer without a
    spare core. A preference trial learner offers it through
    :class:`app.contracts.spec.OffersLookAhead`, an evaluative one through
    :class:`~app.contracts.spec.OffersBranches` (:mod:`app.workers.branch_ahead`).
    """
    if mode == "0":
        return None
    drawing = {
        "renderer": lambda: teacher.renderer,
        "folder": folder,
        "max_frames": getattr(teacher, "max_frames", 25),
        "spare": None if mode == "both" else spare,
    }
    if isinstance(trial_learner, OffersBranches):  # evaluative: app.workers.branch_ahead
        from app.workers.branch_ahead import BranchAhead

        branches = trial_learner.look_ahead_branches(getattr(teacher, "moment_recorded", None))
        return None if branches is None else BranchAhead(branches, **drawing)
    if not isinstance(trial_learner, OffersLookAhead):
        return None
    learner = trial_learner.look_ahead_learner()
    if not isinstance(learner, LookAheadLearner):
        return None
    return LookAhead(learner, cache=lambda: getattr(teacher, "clip_cache", None), **drawing)

"""Look-ahead for evaluative queries: the learner's next steps and clip, for each answer, while the person watches.

After an evaluative answer the learner takes its next steps up to its next query (each
with its gradient steps: 8 of batch 512 in a human-study trial, about 70 ms a step
here) and the web teacher draws and encodes that query's clip; the participant waits
for all of it. While the web teacher waits for the answer to query t,
:class:`BranchAhead` does that work ahead, in pieces between the teacher's answer
checks, on the trial's :class:`learners.evaluative.branching.Branches`:

Also before the learner trains (its ``learning_starts``, 500 steps in a human-study
trial), when each answer's next steps are cheap: the branch's next query, with its clip,
is what :mod:`app.services.next_query` leaves on disk for the web process to store on the
answer, which needs a branch per answer whatever the learner's phase. Then the work
starts only once the query has been shown ``start_after_s`` (a key pressed at once would
otherwise share its core with branches it gains nothing from).

1. for each answer, most given first (U, T, Y on ties), a spare learner runs the asked
   step again with that answer and goes on to its next query, one step per piece. With
   a core to spare (render-ahead's rule: at most half the cores run learners) all three
   answers; otherwise only the most given one, since the others' work would be another
   participant's wait (before the learner trains, an answer without a branch of its own
   still finds its clip drawn: below). Spare learners are built at the trial's first
   query (its clip is the longest, and a trial started ahead waits there while its
   person reads the last trial's result) before its participant's page shows it or once
   it has been shown for ``build_after_s``, and otherwise when first needed, one per
   wait, once the query has been shown that long: building one takes about as long as
   a trial's learner (0.3 s here with an env built ahead, ``app.workers.preload``; up
   to 1.5 s without) and cannot be interrupted, so an answer that comes meanwhile waits
   for it;
2. the clip of each ready branch's next query, drawn (two frames per piece, through the
   worker's renderer and so its frame cache: the branches' moments were handed to it as
   they were recorded) and encoded into ``<clips>/<trial>/ahead/``.

When the answer comes, the trial's run adopts that answer's branch
(:func:`learners.evaluative.branching.learn_with_branches`): its next query is asked at
once, and the web teacher moves its ready clip into place (:meth:`take`). A branch still
computing is adopted as it is and goes on from there; without a branch the learner
takes the answer as before. Clips and frames go by what their moments show (the
snapshots' content, for a simulated scene), so an answer without a branch of its own
still finds the clip, or the frames, of another answer's branch that took the same
steps: before the learner trains, every answer's next steps are the same random ones.
Nothing of a branch not taken reaches the database or a checkpoint; the clip files are
scratch (the folder is emptied when a worker starts).

The server setting ``look_ahead`` "0" turns it off; "both" runs every answer's branch
even without a spare core.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from app.contracts.spec import ClipRenderer
from app.workers.clips import write_clip
from app.workers.render_ahead import ClipsAhead, MomentKeys

log = logging.getLogger("dualguide.worker")

FRAMES_PER_PIECE = 2


class BranchAhead(ClipsAhead):
    """The web teacher's look-ahead for an evaluative trial (see the module doc).

    branches: the trial learner's :class:`~learners.evaluative.branching.Branches`.
    renderer: the worker's clip renderer, or a callable returning it.
    folder: scratch folder for ready clips (emptied now).
    max_frames: a clip shows the last ``max_frames`` moments (as the web teacher).
    spare: whether the server has a core to spare; None: always.
    build_after_s: a spare learner is built only once the query has waited this long.
    start_after_s: before the learner trains, no work starts until the query has waited
        this long (a key pressed at once then shares no core with it; a person's look
        leaves the branches time to have the next query ready).
    """

    def __init__(
        self,
        branches: Any,
        renderer: ClipRenderer | Callable[[], ClipRenderer],
        folder: Path,
        max_frames: int = 25,
        spare: Callable[[], bool] | None = None,
        build_after_s: float = 0.3,
        start_after_s: float = 0.3,
    ) -> None:
        self.branches = branches
        self._init_drawing(renderer, folder, max_frames, spare)
        self.build_after_s = build_after_s
        self.start_after_s = start_after_s
        self._step: int | None = None
        self._since = 0.0
        self._shown: float | None = None  # when the participant's page showed the query
        self._built_this_wait = False
        self._order: list[int] = []
        self._drawing: Iterator[None] | None = None
        self._ready: dict[tuple[int, ...], tuple[Path, list[Any]]] = {}
        self._made = 0
        self._keys: MomentKeys | None = None
        self.broken = False
        self.clips = 0  # clips encoded ahead (for the benchmark and tests)
        self.taken = 0  # ready clips used for a query

    # -- the web teacher's side ------------------------------------------------------------
    def work(self, seconds: float) -> float:
        """Do look-ahead pieces for up to ``seconds``; the seconds left unused."""
        deadline = time.monotonic() + seconds
        step = self.branches.pending_step
        if step is None or self.broken:
            return seconds
        if step != self._step:  # a new query is being asked: plan for its answers
            self._step, self._since, self._shown = step, time.monotonic(), None
            self._built_this_wait, self._drawing = False, None
            self._order = self.branches.order()
        if not self.branches.training and time.monotonic() - self._since < self.start_after_s:
            return seconds  # (before training: only once the person has looked a moment)
        try:
            while time.monotonic() < deadline and self._piece():
                pass
        except Exception:  # noqa: BLE001 (look-ahead is an optimisation: the learner goes on)
            log.exception("evaluative look-ahead failed; the trial goes on without it")
            self.broken = True
            self.branches.drop()
        return max(0.0, deadline - time.monotonic())

    def seen(self, for_s: float) -> None:
        """The participant's page has shown the pending query for ``for_s`` seconds."""
        if self._shown is None and self._step is not None:
            self._shown = time.monotonic() - for_s

    def finish(self, answer: int) -> None:
        """The answer came (the trial's run adopts its branch; nothing to finish here)."""

    def key(self, snapshots: list[Any]) -> tuple[Any, ...]:
        """What identifies a clip: its moments by content where the renderer draws the same
        from the same content (the worker's frame cache's keys), so a branch's clip serves
        any answer whose next steps show the same moments."""
        if self._keys is None:
            renderer = self.renderer
            self._keys = getattr(renderer, "moment_key", None) or MomentKeys.of(renderer)
        return tuple(self._keys(s) for s in list(snapshots)[-self.max_frames :])

    def take(self, snapshots: list[Any]) -> Path | None:
        """The ready clip file of these moments (the caller moves it), or None."""
        path, _ = self._ready.pop(self.key(snapshots), (None, None))
        if path is not None and path.exists():
            self.taken += 1
            return path
        return None

    def ready_next(self) -> Iterator[tuple[int, Any, list[Path]]]:
        """(answer, its next query, that query's drawn clips) of each branch drawn so far."""
        for answer, query in self.branches.ready_queries():
            entry = self._ready.get(self.key(list(query.recent_snapshots)[-self.max_frames :]))
            if entry is not None and entry[0].exists():
                yield answer, query, [entry[0]]

    def discard(self) -> None:
        """Drop every ready clip (the branches not chosen)."""
        for path, _ in self._ready.values():
            path.unlink(missing_ok=True)
        self._ready.clear()
        self._drawing = None

    # -- the work, in pieces ---------------------------------------------------------------
    def _piece(self) -> bool:
        """One piece of work; False when there is nothing left to do for this query."""
        branches = self.branches
        answers = self._order if self._has_spare_core() else self._order[:1]
        watched = None if self._shown is None else time.monotonic() - self._shown
        if (
            branches.first_query
            and branches.built < len(answers)
            and (watched is None or watched >= self.build_after_s)
        ):
            # the trial's first query: a trial started ahead waits here while its person
            # reads the last result, and its clip is the longest (every step since the
            # start), so the spare learners are built now rather than during later waits;
            # but not in a participant's first moments of watching: a key pressed at once
            # would wait for the build
            branches.make_spare()
            return True
        for answer in answers:
            if answer not in branches.branches:
                if branches.start(answer):
                    return True
                waited = time.monotonic() - self._since if watched is None else watched
                if (
                    branches.spare_needed()
                    and not self._built_this_wait
                    and waited >= self.build_after_s
                ):
                    self._built_this_wait = True
                    branches.make_spare()
                    return True
                continue
            if branches.step(answer):
                return True
        if self._drawing is None:
            if not self._to_draw():
                return False
            self._drawing = self._draw_ready()
        try:
            next(self._drawing)
        except StopIteration:
            self._drawing = None
        return True

    def _to_draw(self) -> list[list[Any]]:
        """The moments of each ready branch's next query whose clip is not drawn yet."""
        out = []
        for _, query in self.branches.ready_queries():
            moments = list(query.recent_snapshots)[-self.max_frames :]
            if self.key(moments) not in self._ready:
                out.append(moments)
        return out

    def _draw_ready(self) -> Iterator[None]:
        for moments in self._to_draw():
            key = self.key(moments)
            frames: list[np.ndarray] = []
            for i in range(0, len(moments), FRAMES_PER_PIECE):
                frames += self.renderer.frames(moments[i : i + FRAMES_PER_PIECE])
                yield
            self._made += 1
            path = self.folder / f"{self._step:07d}-{self._made}.mp4"
            write_clip(frames, path, self.renderer.fps)
            self._ready[key] = (path, moments)  # (kept alive: their ids stay theirs)
            self.clips += 1
            yield

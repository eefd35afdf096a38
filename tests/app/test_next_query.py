"""The next query left on disk by the worker's look-ahead and stored by the answer.

Real SQLite, the real web teacher, and a stand-in look-ahead that says which next query
each answer leads to (the real one, ``app.workers.branch_ahead``, runs learners: it is
tested end to end in ``tests/app/test_evaluative_look_ahead.py``).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from sqlalchemy import select

from app.db import make_engine, make_sessionmaker, upgrade_to_head
from app.models import Query, Trial
from app.services import next_query
from app.workers.web_teacher import WebTeacher
from learners.teacher import BAD, GOOD, NO_FEEDBACK, EvaluativeQuery
from tests.studies import answer_when_stored, leased_trial


class DotRenderer:
    """Frames of one grey level per snapshot (an int)."""

    fps = 5

    def frames(self, snapshots: list[int]) -> list[np.ndarray]:
        return [np.full((16, 16, 3), 10 * s % 255, dtype=np.uint8) for s in snapshots]


def _query(step: int, snapshots: list[int]) -> EvaluativeQuery:
    return EvaluativeQuery(
        step=step,
        state=np.zeros(2),
        action=np.zeros(2),
        abstract_state=np.array([True, False]),
        recent_snapshots=snapshots,
        info={"episode": np.int64(0), "step": step},
    )


class ReadyAhead:
    """A look-ahead whose next query for each answer is drawn already (a clip per answer)."""

    def __init__(self, folder: Path, nexts: dict[int, EvaluativeQuery]) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.ready = []
        for answer, query in nexts.items():
            clip = folder / f"ahead-{answer}.mp4"
            clip.write_bytes(b"clip of answer %d" % answer)
            self.ready.append((answer, query, [clip]))
        self.discarded = 0

    def work(self, seconds: float) -> float:
        return seconds

    def ready_next(self) -> Any:
        yield from self.ready

    def take(self, snapshots: list[Any]) -> None:
        return None

    def discard(self) -> None:
        self.discarded += 1

    def finish(self, answer: int) -> None:
        pass


def _setup(tmp_path: Path) -> tuple[Any, int, Path]:
    url = f"sqlite:///{tmp_path / 'next.db'}"
    upgrade_to_head(url)
    sessions = make_sessionmaker(make_engine(url))
    return sessions, leased_trial(sessions, "next"), tmp_path / "clips"


def _answer(sessions: Any, clips: Path, trial_id: int, seq: int, answer: int) -> Query | None:
    """What the web process does on the participant's key: commit, then promote."""
    query_id = answer_when_stored(sessions, trial_id, seq, answer, key="X")
    assert query_id is not None, f"query {seq} was never stored"
    with sessions() as db:
        made = next_query.promote(db, clips, db.get(Query, query_id), answer)
        return None if made is None else db.get(Query, made.id)


def test_the_answer_stores_the_next_query_the_worker_left_and_the_worker_waits_on_it(
    tmp_path: Path,
) -> None:
    sessions, trial_id, clips = _setup(tmp_path)
    teacher = WebTeacher(sessions, trial_id, "lease", clips, DotRenderer(), poll_s=0.02)
    nexts = {GOOD: _query(9, [7, 8, 9]), BAD: _query(12, [7, 8, 12]), NO_FEEDBACK: _query(9, [9])}
    teacher.look_ahead = ReadyAhead(tmp_path / "ahead", nexts)

    promoted: list[Query | None] = []
    web = threading.Thread(
        target=lambda: promoted.append(_answer(sessions, clips, trial_id, 0, BAD))
    )
    # (the web process answers once the worker has left the candidates)
    while_waiting = threading.Thread(
        target=lambda: (
            _until(lambda: len(list(next_query.folder(clips, trial_id).glob("*.json"))) == 3),
            web.start(),
        )
    )
    while_waiting.start()
    assert teacher.ask(_query(5, [3, 4, 5])) == BAD
    while_waiting.join()
    web.join()

    # the candidate of answer BAD, stored as query 1 by the web process, as the worker
    # would have stored it: kind, step, abstract state, info, its clip and the clip's hash
    (row,) = promoted
    assert row is not None
    assert (row.seq, row.kind, row.step) == (1, "evaluative", 12)
    assert row.abstract_state == [1, 0] and row.info == {"episode": 0, "step": 12}
    assert row.clip_path == f"{trial_id}/00001-m1-a.mp4"
    assert (clips / row.clip_path).read_bytes() == b"clip of answer -1"
    from app.core.version import sha256_of

    assert row.clip_sha256 == sha256_of(clips / row.clip_path)
    with sessions() as db:
        trial = db.get(Trial, trial_id)
        assert (trial.latest_clip, trial.steps_done) == (row.clip_path, 12)

    # the worker's next ask finds query 1 stored: it waits on it (no second row, no clip
    # drawn), and the candidates of the answers not given are gone
    ahead = teacher.look_ahead
    ahead.ready = []  # (nothing ready for query 1's answers)
    answering = threading.Thread(target=lambda: _answer(sessions, clips, trial_id, 1, GOOD))
    answering.start()
    assert teacher.ask(nexts[BAD]) == GOOD
    answering.join()
    assert ahead.discarded >= 1
    with sessions() as db:
        rows = db.scalars(select(Query).where(Query.trial_id == trial_id).order_by(Query.seq))
        assert [(q.seq, q.clip_path) for q in rows] == [
            (0, f"{trial_id}/00000-a.mp4"),
            (1, f"{trial_id}/00001-m1-a.mp4"),
        ]
    assert sorted(p.name for p in (clips / str(trial_id)).glob("*.mp4")) == [
        "00000-a.mp4",
        "00001-m1-a.mp4",
    ]
    assert list(next_query.folder(clips, trial_id).glob("*.json")) == []


def test_promote_stores_only_a_sound_candidate_once(tmp_path: Path) -> None:
    sessions, trial_id, clips = _setup(tmp_path)
    with sessions() as db:
        first = Query(trial_id=trial_id, seq=0, kind="evaluative", step=3, clip_path="x.mp4")
        db.add(first)
        db.commit()
        first_id = first.id

    def leave(answer: int, **changes: Any) -> None:
        rel = next_query.clip_name(trial_id, 1, answer)
        (clips / rel).parent.mkdir(parents=True, exist_ok=True)
        (clips / rel).write_bytes(b"x")
        row = {"kind": "evaluative", "step": 8, "stops_at_step": True, "clips": [rel]}
        next_query.write(clips, trial_id, 1, answer, {**row, **changes})

    def promote(answer: int) -> Query | None:
        with sessions() as db:
            return next_query.promote(db, clips, db.get(Query, first_id), answer)

    assert promote(GOOD) is None  # nothing left on disk
    leave(BAD)
    assert promote(GOOD) is None  # only another answer's
    leave(GOOD, clips=[f"{trial_id}/gone.mp4"])
    assert promote(GOOD) is None  # its clip is missing
    path = next_query.record_path(clips, trial_id, 1, GOOD)
    path.write_text("{not json")
    assert promote(GOOD) is None
    path.write_text(path.read_text().replace("{not json", '{"trial_id": 99}'))
    assert promote(GOOD) is None  # names another trial
    leave(GOOD)
    made = promote(GOOD)
    assert made is not None and made.seq == 1
    assert promote(GOOD) is None and promote(BAD) is None  # stored once
    with sessions() as db:
        assert db.scalar(select(Query.step).where(Query.seq == 1)) == 8

    # a finished trial gets no new query
    with sessions() as db:
        db.get(Trial, trial_id).status = "done"
        later = Query(trial_id=trial_id, seq=2, kind="evaluative", step=9, clip_path="y.mp4")
        db.add(later)
        db.commit()
        later_id = later.id
    rel = next_query.clip_name(trial_id, 3, GOOD)
    (clips / rel).write_bytes(b"x")
    next_query.write(clips, trial_id, 3, GOOD, {"kind": "evaluative", "step": 10, "clips": [rel]})
    with sessions() as db:
        assert next_query.promote(db, clips, db.get(Query, later_id), GOOD) is None


def _until(done: Any, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


class PlainBranches:
    """Branches of a learner that does not train yet, at its query of step 5 (a stand-in)."""

    pending_step = 5
    training = False
    first_query = True
    built = 0

    def __init__(self) -> None:
        self.spares_made = 0

    def order(self) -> list[int]:
        return [GOOD, BAD, NO_FEEDBACK]

    def make_spare(self) -> None:
        self.spares_made += 1
        self.built += 1

    # (nothing else to do: no branch is started)
    branches: ClassVar[dict] = {}

    def start(self, answer: int) -> bool:
        return False

    def spare_needed(self) -> bool:
        return False

    def ready_queries(self) -> list:
        return []

    def drop(self) -> None:
        pass


def test_before_the_learner_trains_the_branches_wait_for_a_look(tmp_path: Path) -> None:
    from app.workers.branch_ahead import BranchAhead

    branches = PlainBranches()
    ahead = BranchAhead(branches, DotRenderer(), tmp_path / "ahead", start_after_s=0.3)
    assert ahead.work(0.05) == 0.05 and branches.spares_made == 0  # a key now costs nothing
    time.sleep(0.35)
    ahead.work(0.05)
    assert branches.spares_made >= 1  # once the query has been shown a moment
    branches.training = True  # (a training learner's branches start at once)
    branches.pending_step, branches.built, branches.spares_made = 6, 0, 0
    ahead.work(0.05)
    assert branches.spares_made >= 1


def test_no_spare_learner_is_built_at_a_first_query_its_participant_watches(
    tmp_path: Path,
) -> None:
    """Building a spare learner cannot be interrupted (0.3-1.5 s): at a trial's first query
    the spares are built while its page has not shown it (a trial started ahead), or once
    it has been watched ``build_after_s`` (a key pressed at once waits for no build)."""
    from app.workers.branch_ahead import BranchAhead

    class Needing(PlainBranches):
        training = True  # (no look-first gate: the build rule alone)

        def spare_needed(self) -> bool:
            return self.built < 3

    unseen = Needing()
    BranchAhead(unseen, DotRenderer(), tmp_path / "a", build_after_s=0.3).work(0.05)
    assert unseen.spares_made >= 1  # nobody watches yet: built at once

    watched = Needing()
    ahead = BranchAhead(watched, DotRenderer(), tmp_path / "b", build_after_s=0.3)
    ahead.work(0.0)  # (the query's wait begins)
    ahead.seen(0.05)  # the page showed it 50 ms ago
    ahead.work(0.05)
    assert watched.spares_made == 0  # an answer now would wait for a build
    time.sleep(0.3)
    ahead.work(0.05)
    assert watched.spares_made == 3  # watched long enough: all of them (the longest clip)

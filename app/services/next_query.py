"""The next query, ready before the answer: left on disk by the worker, stored by the answer.

While a participant watches query ``seq``, the trial's look-ahead runs the learner on
with each answer (evaluative: its next steps, :mod:`app.workers.branch_ahead`; preference:
the belief's update and the next pair's choice, :mod:`app.workers.look_ahead`) and draws
the clips of the query each answer leads to. The worker leaves each such query on disk as
a *candidate*: ``<clips>/<trial>/next/<seq+1>-<answer>.json`` (the query row's fields)
beside its clips ``<clips>/<trial>/<seq+1>-<answer>-a.mp4`` (and ``-b.mp4``). When the participant's answer to
``seq`` is committed, the web process stores the candidate of that answer as query
``seq + 1`` (:func:`promote`), in the same request: the page has its next query without
waiting on the worker, and after a crash without waiting for a new worker to start, build
its learner and replay to that point.

Why this is exact: a candidate for (``seq``, answer) is the query the learner asks after
that answer, given every earlier answer, which are stored and never change; the branch
that made it runs the learner's step again with that answer, bit for bit as the learner
would (``tests/learners/test_evaluative_branching.py``,
``tests/learners/test_preference_lookahead.py``). The worker that goes on (the
trial's, or a new one replaying from its checkpoint) finds query ``seq + 1`` stored and
waits on it as on any query a crashed run had stored (``WebTeacher._ask``); the row's
unique (trial, seq) settles a race between the two writers.

Not written: for a catch query due next (its seq is the catch query's), for a trial whose
clips go into the database (``clip_sink``, a Ray worker on another machine: the web
process cannot read its disk), and with look-ahead off. The worker removes the candidates
of a query once it is stored (:func:`tidy`).

**A trial's first query, ready before its worker starts.** ``dualguide study create`` (and
``dualguide study prepare``) runs each participant's first trial up to its first query in
the real learner and leaves it on disk as that trial's *first* candidate
(``<clips>/<trial>/next/00000-first.json``), with the next query of each answer to it
(:mod:`app.workers.first_query`). The participant's Start stores it (:func:`promote_first`),
so the first clip plays without waiting on a fork server's warm-up, a worker, its learner
and its first steps, even the moment the server has started; the worker that starts
finds it stored and waits on it. A first candidate records what decides it besides the
trial's seed (the code version, the learner factory, the clip length, the preference pool
size: ``fingerprint``); one made under other settings is removed unused. Not made for a
real arm's task (its first query is the arm's and the camera's, not the seed's).
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.models import Query, Trial, utcnow
from app.services.page_state import FINISHED
from app.status import TrialStatus

log = logging.getLogger("dualguide.next_query")

FOLDER = "next"


def folder(clips_dir: Path, trial_id: int) -> Path:
    """Where a trial's candidates lie."""
    return Path(clips_dir) / str(trial_id) / FOLDER


def record_path(clips_dir: Path, trial_id: int, seq: int, answer: int | None) -> Path:
    """The candidate record of query ``seq`` after ``answer`` to query ``seq - 1``
    (answer None: the trial's first query, ``seq`` 0)."""
    return folder(clips_dir, trial_id) / f"{seq:05d}-{_tag(answer)}.json"


def clip_name(trial_id: int, seq: int, answer: int | None, which: str = "a") -> str:
    """A candidate clip's path relative to the clips folder (where its query row points)."""
    return f"{trial_id}/{seq:05d}-{_tag(answer)}-{which}.mp4"


def write(
    clips_dir: Path, trial_id: int, seq: int, answer: int | None, row: dict[str, Any]
) -> Path:
    """Leave a candidate (``row``: the query's fields, its clips already in place).

    Written whole or not at all (a temporary file renamed), so a reader never sees half.
    """
    path = record_path(clips_dir, trial_id, seq, answer)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps({**row, "trial_id": trial_id, "seq": seq, "answer": answer}))
    os.replace(tmp, path)
    return path


def read(clips_dir: Path, trial_id: int, seq: int, answer: int | None) -> dict[str, Any] | None:
    """The candidate of query ``seq`` after ``answer``, or None (none, or not readable)."""
    path = record_path(clips_dir, trial_id, seq, answer)
    try:
        row = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        log.warning("unreadable next-query candidate %s: ignored", path)
        return None
    if (row.get("trial_id"), row.get("seq"), row.get("answer")) != (trial_id, seq, answer):
        log.warning("next-query candidate %s names another query: ignored", path)
        return None
    for rel in row.get("clips", []):
        if not (Path(clips_dir) / rel).is_file():
            return None
    return row


def promote(db: Session, clips_dir: Path, answered: Query, answer: int) -> Query | None:
    """Store the candidate that follows ``answered``'s ``answer`` as the trial's next query.

    Call with the answer committed. Returns the stored query, or None: no candidate, the
    next query stored already (by the worker, or a catch query), or the trial not running
    any more. Commits.
    """
    seq = answered.seq + 1
    row = read(clips_dir, answered.trial_id, seq, answer)
    if row is None:
        return None
    return _store(db, db.get(Trial, answered.trial_id), seq, row)


def fingerprint(settings: Any) -> dict[str, Any]:
    """What a trial's first query depends on besides the trial itself (its seed, its
    condition): a first candidate made under another is not used."""
    from app.core.version import code_version

    return {
        "code_version": code_version(),
        "learner_factory": str(settings.learner_factory or ""),
        "clip_max_frames": int(settings.clip_max_frames),
        "preference_pool_size": int(settings.preference_pool_size),
    }


def promote_first(db: Session, settings: Any, trial: Trial) -> Query | None:
    """Store ``trial``'s first candidate as its query 0 (the participant has reached it).

    None: no first candidate, one made under other settings (:func:`fingerprint`), a query
    stored already, or the trial finished. Commits when it stores.
    """
    row = read(settings.clips_dir, trial.id, 0, None)
    if row is None:
        return None
    if row.get("fingerprint") != fingerprint(settings):
        log.info("trial %s: its first query was made under other settings: unused", trial.id)
        tidy(settings.clips_dir, trial.id, 1, set())  # (its answers' next queries with it)
        return None
    return _store(db, trial, 0, row)


def first_queries(db: Session, study_id: int, settings: Any) -> tuple[list[int], list[int]]:
    """The study's participants yet to start, by their first trial's id: those whose first
    query is made ahead under these settings, and those whose is not (both in participant
    order). A trial with a query stored, or started, is in neither; nor is any trial of a
    real arm's task (its first query is what the arm and the camera give, not the seed's)."""
    from app.models import Participant, Study
    from learners import catalog

    task = db.scalar(select(Study.task).where(Study.id == study_id))
    if task is None or catalog.task(task).real:
        return [], []

    trials = db.scalars(
        select(Trial.id)
        .join(Participant, Trial.participant_id == Participant.id)
        .where(
            Participant.study_id == study_id,
            Trial.position == 0,
            Trial.status == TrialStatus.PENDING,
            ~select(Query.id).where(Query.trial_id == Trial.id).exists(),
        )
        .order_by(Participant.number)
    ).all()
    made: list[int] = []
    todo: list[int] = []
    stamp = fingerprint(settings)
    for trial_id in trials:
        row = read(settings.clips_dir, trial_id, 0, None)
        (made if row is not None and row.get("fingerprint") == stamp else todo).append(trial_id)
    return made, todo


def _store(db: Session, trial: Trial | None, seq: int, row: dict[str, Any]) -> Query | None:
    """The candidate ``row`` stored as ``trial``'s query ``seq`` (None: not stored; commits)."""
    if trial is None or trial.status in (*FINISHED, TrialStatus.CANCELLED):
        return None
    if db.scalar(select(Query.id).where(Query.trial_id == trial.id, Query.seq == seq)):
        return None
    clips = list(row["clips"])
    query = Query(
        trial_id=trial.id,
        seq=seq,
        kind=row["kind"],
        step=int(row["step"]),
        abstract_state=row.get("abstract_state"),
        info=row.get("info"),
        **Query.clip_columns(clips, list(row.get("sha256", []))),
    )
    db.add(query)
    trial.latest_clip = clips[0]
    trial.heartbeat_at = utcnow()
    if row.get("stops_at_step"):  # as the worker's own store: progress shows where it stopped
        trial.steps_done = max(trial.steps_done, int(row["step"]))
    try:
        db.commit()
    except IntegrityError:  # the worker stored it meanwhile: its row stands
        db.rollback()
        return None
    return query


def tidy(clips_dir: Path, trial_id: int, upto_seq: int, keep: set[str]) -> None:
    """Remove the candidates of queries ``<= upto_seq`` (stored now), but the clips in ``keep``."""
    where = folder(clips_dir, trial_id)
    if not where.is_dir():
        return
    root = Path(clips_dir)
    for path in where.glob("*.json"):
        try:
            seq = int(path.name.split("-", 1)[0])
        except ValueError:
            continue
        if seq > upto_seq:
            continue
        try:
            row = json.loads(path.read_text())
            clips = row.get("clips", [])
        except (OSError, ValueError):
            clips = []
        for rel in clips:
            if rel not in keep:
                (root / rel).unlink(missing_ok=True)
        path.unlink(missing_ok=True)


def _tag(answer: int | None) -> str:
    if answer is None:
        return "first"
    return f"m{-int(answer)}" if int(answer) < 0 else str(int(answer))

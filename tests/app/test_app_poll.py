"""The fast state poll (``poll.read_state``) gives what ``flow.participant_state`` gives.

A real SQLite file brought to head by Alembic; participants are put in every phase and
trial status by writing the rows the server writes, then both paths are asked. The ORM
path's writes (a paused trial queued again, ``shown_at`` of the query it returns) must be
the writes the fast path reports, and applying them must leave the same rows.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from sqlalchemy import select

from app.core.config import load_settings
from app.core.errors import NotFound
from app.db import make_engine, make_sessionmaker, upgrade_to_head
from app.models import Participant, Query, Response, Trial, utcnow
from app.services import flow, poll
from app.services.studies import StudySpec, create_study


def _setup(db, participant: Participant, guidance: str, case: str) -> None:  # noqa: ANN001
    """Put ``participant`` in the situation ``case`` names."""
    if case == "instructions":
        return
    flow.start(db, participant)
    trial = participant.trials[0]
    if case == "queued":
        return
    trial.status = "running"
    trial.steps_done = 7
    if case == "running_empty":
        db.flush()
        return
    for seq in range(3):
        info = {"hint": "look left"} if seq == 1 else {}
        if guidance == "preference":
            info.update(features_a=[1.0, 2.0], features_b=[0.5, -1.0])
        db.add(
            Query(
                trial_id=trial.id,
                seq=seq,
                kind=guidance,
                step=seq,
                abstract_state=[seq, 1],
                info=info,
                clip_path=None if seq == 2 else f"{trial.id}/{seq}-a.mp4",
                clip_path_b=f"{trial.id}/{seq}-b.mp4" if guidance == "preference" else None,
            )
        )
    db.flush()
    first = trial.queries[0]
    db.add(Response(query_id=first.id, answer=1, key="U", answered_at=utcnow()))
    if case == "shown":
        trial.queries[1].shown_at = utcnow()
    elif case == "paused":
        trial.status = "paused"
    elif case == "idle":  # its query went unanswered too long: a key resumes it, no poll
        trial.status = "idle"
    elif case == "all_answered":
        for q in trial.queries[1:]:
            db.add(Response(query_id=q.id, answer=-1, key="T", answered_at=utcnow()))
    elif case in ("done", "failed"):
        trial.status = case
        trial.theta = [0.5, -2.0]
        trial.feature_names = ["reach", "effort"]
    elif case == "second_trial":
        trial.status = "done"
        db.flush()
        flow.advance(db, participant)
    elif case == "survey":
        participant.phase = "survey"
    elif case == "withdrawn":
        flow.withdraw(db, participant)
    db.flush()


CASES = [
    "instructions",
    "queued",
    "running_empty",
    "pending",
    "shown",
    "paused",
    "idle",
    "all_answered",
    "done",
    "failed",
    "second_trial",
    "survey",
    "withdrawn",
]


@pytest.mark.parametrize("guidance", ["evaluative", "preference"])
def test_fast_poll_matches_orm_state_and_writes(tmp_path: Path, guidance: str) -> None:
    settings = load_settings(data_dir=tmp_path)
    upgrade_to_head(settings.database_url)
    engine = make_engine(settings.database_url)
    sessions = make_sessionmaker(engine)
    try:
        with sessions() as db:
            study = create_study(
                db, StudySpec(name="poll", guidance=guidance, budget=5, n_participants=len(CASES))
            )
            tokens = {}
            for case, participant in zip(CASES, study.participants, strict=True):
                _setup(db, participant, guidance, case)
                tokens[case] = participant.token
            db.commit()
        phases = set()
        for case, token in tokens.items():
            with engine.connect() as conn:
                fast, trial_id, writes = poll.read_state(conn, token)
            with sessions() as db:
                participant = flow.participant_by_token(db, token)
                trial = flow.current_trial(participant)
                was_paused = trial is not None and trial.status == "paused"
                unshown = set(db.scalars(select(Query.id).where(Query.shown_at.is_(None))))
                orm = flow.participant_state(db, participant)
                assert fast == orm, case
                assert trial_id == (trial.id if trial is not None else None), case
                assert writes.resume_trial == (trial.id if was_paused else None), case
                now_unshown = set(db.scalars(select(Query.id).where(Query.shown_at.is_(None))))
                shown = sorted(unshown - now_unshown)  # what the ORM path marked shown
                assert [writes.shown_query] == (shown or [None]), case
                db.rollback()
            with sessions() as db:  # the actions' path: read in a session's connection
                assert poll.state_after_change(db, token) == fast, case
                db.rollback()
            with engine.begin() as conn:
                poll.apply_writes(conn, writes)
            with engine.connect() as conn:
                again, _, repeat = poll.read_state(conn, token)
            assert again == fast and not repeat, case  # written: the next poll writes nothing
            phases.add(fast["phase"])
        assert phases == {"instructions", "trial", "trial_done", "survey", "withdrawn"}
        with sessions() as db:
            paused = db.scalar(select(Participant).where(Participant.token == tokens["paused"]))
            assert paused.trials[0].status == "queued"
            pending = db.scalar(select(Query).join(Trial).where(Trial.id == paused.trials[0].id))
            assert pending is not None
            idle = db.scalar(select(Participant).where(Participant.token == tokens["idle"]))
            assert idle.trials[0].status == "idle"  # polled, not resumed
        with engine.connect() as conn:
            state, _, _ = poll.read_state(conn, tokens["idle"])
        assert state["query"] is None and state["trial"]["waiting_on"] == "idle"
        with engine.connect() as conn, pytest.raises(NotFound, match="unknown participant"):
            poll.read_state(conn, "no-such-token")
    finally:
        engine.dispose()

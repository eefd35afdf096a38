"""A participant's pages (``/p/<token>``) and the JSON calls its page (and the bot) makes."""

from __future__ import annotations

import hashlib
import logging
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from anyio import CapacityLimiter, to_thread
from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, JSONResponse, Response
from pydantic import BaseModel, Field
from sqlalchemy import select
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session

from app import guidance
from app.contracts import protocol
from app.core.text import Text
from app.db import poll_engine, session_scope
from app.deps import DbSession, templates
from app.models import Participant, Trial, utcnow
from app.services import flow, next_query, poll
from app.status import Phase

router = APIRouter(tags=["participant"])
log = logging.getLogger("dualguide.web")

#: Held by this process's participant writes from their first write to their commit. SQLite
#: lets one writer in at a time and makes the others retry with growing sleeps (up to 100 ms
#: each); queued on this lock instead, a burst of writes (50 participants pressing start in
#: the same second) goes through one after another without those sleeps, and each write
#: holds SQLite's lock only for its own statements (committed at once, not after the route's
#: reads and thread-pool hops).
_WRITES = threading.Lock()
#: the same lock, for the other routes that write participant rows (``/s/<slug>``)
WRITES = _WRITES


class AnswerIn(BaseModel):
    """A key pressed for a query: one of its guidance type's keys (``app.guidance``)."""

    query_id: int
    key: Text = Field(max_length=8)


@router.get("/p/{token}", response_class=HTMLResponse)
def participant_page(token: str, request: Request, db: DbSession) -> HTMLResponse:
    """The page the participant is on now (the server decides which)."""
    participant = flow.participant_by_token(db, token)
    if participant.opened_at is None:  # the public link never hands this slot out now
        with _WRITES:
            participant.opened_at = utcnow()
            db.commit()
    if request.app.state.settings.prestart:  # its robot starts while they read this page
        with _WRITES:
            if flow.prestart(db, flow.upcoming_trial(participant)):
                db.commit()
    _seen(request, participant)
    state = flow.participant_state(db, participant)
    study = participant.study
    kind = guidance.get(study.guidance)
    context: dict[str, Any] = {
        "token": token,
        "study": study,
        "participant": participant,
        "state": state,
        "guidance": kind,
        "page_data": {"token": token, **kind.page_data()},
        "task_name": protocol.TASK_TITLES.get(study.task, study.task),
    }
    if state["reward"]:
        context["reward_rows"] = reward_rows(state["reward"])
    if state["phase"] == Phase.SURVEY:
        context["questions"] = kind.survey_questions(len(participant.trials))
        context["trials"] = participant.trials
        if kind.shows_reward:  # question 2 asks about these (appendix 4.3)
            context["rewards"] = [
                reward_rows({"feature_names": t.feature_names, "theta": t.theta})
                for t in participant.trials
            ]
    return templates.TemplateResponse(request, f"participant/{state['phase']}.html", context)


def _seen(request: Request, participant: Any) -> None:
    """Tell the supervisor the participant is here (an away participant's robot pauses).

    Also for the trial they reach next (started ahead while they read this page), so its
    robot is not paused as if they had gone.
    """
    supervisor = getattr(request.app.state, "supervisor", None)
    if supervisor is None:
        return
    for trial in (flow.current_trial(participant), flow.upcoming_trial(participant)):
        if trial is not None:
            supervisor.touch(trial.id)


@router.get("/p/{token}/api/state")
async def state(token: str, request: Request) -> dict[str, Any]:
    """Where the participant is: phase, trial progress, the query waiting for an answer.

    The page polls this every 0.35 s, so it is answered on the event loop by
    ``poll.read_state`` (two Core statements, no ORM session, no thread-pool hop), and is the
    same dict ``flow.participant_state`` gives. Its writes (a paused trial queued again, a
    query's ``shown_at``) may wait on SQLite's write lock, so they run in a thread, and are
    committed before the answer is sent, as a ``DbSession`` route's are.

    The answer carries an ``ETag`` (a hash of its body); a poll that sends it back in
    ``If-None-Match`` while nothing changed gets ``304 Not Modified`` without a body, so a
    page that waits on the robot re-reads and re-draws nothing. The poll's effects (the
    participant counts as present, its writes) are the same either way.
    """
    with _poll_engine(request).connect() as conn:
        answer_state, trial_id, writes = poll.read_state(conn, token)
    if writes:
        engine = request.app.state.engine
        await to_thread.run_sync(_apply_writes, engine, writes, limiter=_threads(request))
    supervisor = getattr(request.app.state, "supervisor", None)
    if trial_id is not None and supervisor is not None:
        supervisor.touch(trial_id)
    response = JSONResponse(answer_state, headers={"Cache-Control": "no-cache"})
    tag = state_etag(response.body)
    asked = _etags(request.headers.get("if-none-match", ""))
    if tag in asked or "*" in asked:
        return Response(status_code=304, headers={"ETag": tag, "Cache-Control": "no-cache"})
    response.headers["ETag"] = tag
    return response


def state_etag(body: bytes) -> str:
    """The strong entity tag of a state answer: its body's 128-bit BLAKE2b, quoted."""
    return '"' + hashlib.blake2b(body, digest_size=16).hexdigest() + '"'


def _etags(header: str) -> set[str]:
    """The entity tags listed in an ``If-None-Match`` header (weak ones compare as strong)."""
    tags = {t.strip() for t in header.split(",") if t.strip()}
    return {t[2:] if t.startswith("W/") else t for t in tags}


def _poll_engine(request: Request) -> Engine:
    """The app's one-connection engine for polls on the event loop (made on first use)."""
    state = request.app.state
    engine = getattr(state, "poll_engine", None)
    if engine is None:
        engine = state.poll_engine = poll_engine(state.engine)
    return engine


def _apply_writes(engine: Engine, writes: poll.Writes) -> None:
    """Commit a poll's writes on a connection of its own (runs in the thread pool)."""
    with _WRITES, engine.begin() as conn:
        poll.apply_writes(conn, writes)


# The page's actions: ``async`` routes that run their whole session in one thread-pool
# call (``_in_session``) instead of a sync route's three hops (session dependency in, the
# route, the dependency's commit) plus the response check; committed before the answer is
# sent, as ``DbSession`` routes are, with the same answers and errors.


@router.post("/p/{token}/api/start")
async def start(token: str, request: Request) -> dict[str, Any]:
    """Leave the instructions; the first trial's robot starts.

    ``poll.start``: two conditional UPDATEs and the state read, in one transaction on a
    plain connection (no ORM session), in one thread-pool call: the start of a whole class
    at once is the burst of writes this server sees.
    """
    engine = request.app.state.engine

    def work() -> dict[str, Any]:
        with _WRITES, engine.begin() as conn:
            answer = poll.start(conn, token)
        with session_scope(request.app.state.sessions) as db, _WRITES:
            if _promote_first(db, request.app.state.settings, token):  # the answer shows it
                answer = poll.state_after_change(db, token)
        _prestart_early(request, token)
        return answer

    return JSONResponse(await to_thread.run_sync(work, limiter=_threads(request)))


def _promote_first(db: Session, settings: Any, token: str) -> bool:
    """Store the first query of the participant's first trial if it was made ahead
    (``app.workers.first_query``; never fails the request). Whether it was stored.
    The caller holds ``_WRITES``."""
    try:
        trial_id = db.scalar(
            select(Trial.id)
            .join(Participant, Trial.participant_id == Participant.id)
            .where(Participant.token == token, Trial.position == 0)
        )
        if trial_id is None:
            return False
        if not next_query.record_path(settings.clips_dir, trial_id, 0, None).exists():
            return False
        return next_query.promote_first(db, settings, db.get(Trial, trial_id)) is not None
    except Exception:  # noqa: BLE001 (an optimisation: the worker makes the query anyway)
        db.rollback()
        log.exception("storing a first query made ahead failed; its worker makes it")
        return False


def _prestart_early(request: Request, token: str) -> None:
    """With ``prestart_early="1"``: the trial after the one just reached starts now.

    ("auto", the default, is the supervisor's: once the current trial has its first query,
    and only while there is a core for it; ``Supervisor._prestart_early``.)
    """
    settings = request.app.state.settings
    if not settings.prestart or settings.prestart_early != "1":
        return
    with session_scope(request.app.state.sessions) as db:
        participant = flow.participant_by_token(db, token)
        trial = flow.current_trial(participant)
        if trial is not None and trial.position + 1 < len(participant.trials):
            with _WRITES:
                flow.prestart(db, participant.trials[trial.position + 1])
                db.commit()


@router.post("/p/{token}/api/answer")
async def answer(token: str, body: AnswerIn, request: Request) -> dict[str, Any]:
    """Commit the key pressed for a query; the robot continues."""

    def work(db: Session) -> dict[str, Any]:
        participant = flow.participant_by_token(db, token)
        with _WRITES:
            response = flow.answer(db, participant, body.query_id, body.key)
            db.commit()
            reply = {"query_id": body.query_id, "key": response.key, "answer": response.answer}
            # the next query, if the worker's look-ahead left it ready (app.services.next_query)
            _promote_next(db, request.app.state.settings.clips_dir, response)
        supervisor = getattr(request.app.state, "supervisor", None)
        if supervisor is not None:  # committed first, then handed to the worker (Ray)
            trial = response.query.trial
            supervisor.deliver(trial.id, trial.worker_token, body.query_id, response.answer)
        return reply

    return await _in_session(request, work)


def _promote_next(db: Session, clips_dir: Path, response: Any) -> None:
    """Store the next query the answer leads to, if it is ready on disk (never fails the answer)."""
    try:
        next_query.promote(db, clips_dir, response.query, response.answer)
    except Exception:  # noqa: BLE001 (an optimisation: the worker stores the query anyway)
        db.rollback()
        log.exception("storing the next query ready on disk failed; the worker stores it")


@router.post("/p/{token}/api/resume")
async def resume(token: str, request: Request) -> dict[str, Any]:
    """Go on with a trial that went idle (its query unanswered too long): the same query
    is shown again and the robot resumes from its checkpoint (``flow.resume``)."""

    return await _change(request, token, flow.resume)


@router.post("/p/{token}/api/next")
async def next_trial(token: str, request: Request) -> dict[str, Any]:
    """After a finished trial: the next trial, or the survey."""

    return await _change(request, token, flow.advance, then=lambda: _prestart_early(request, token))


@router.post("/p/{token}/api/survey")
async def survey(token: str, body: flow.SurveySubmission, request: Request) -> dict[str, Any]:
    """Submit the post-completion survey (every rating at once) and finish."""

    return await _change(request, token, lambda db, p: flow.submit_survey(db, p, body))


async def _change(
    request: Request,
    token: str,
    action: Callable[[Session, Any], None],
    then: Callable[[], None] | None = None,
) -> Response:
    """``action(db, participant)`` committed, then ``then()``; answers the new page state."""

    def work(db: Session) -> dict[str, Any]:
        participant = flow.participant_by_token(db, token)
        with _WRITES:
            action(db, participant)
            db.commit()
        with _WRITES:  # (writes only if the state needs one: a query shown the first time)
            answer = poll.state_after_change(db, token)
        if then is not None:
            then()
        return answer

    return await _in_session(request, work)


async def _in_session(request: Request, work: Callable[[Session], dict[str, Any]]) -> Response:
    """``work(db)`` in one thread-pool call, committed (or rolled back) before it answers."""

    def run() -> dict[str, Any]:
        with session_scope(request.app.state.sessions) as db:
            return work(db)

    return JSONResponse(await to_thread.run_sync(run, limiter=_threads(request)))


def _threads(request: Request) -> CapacityLimiter:
    """The few threads participant actions run in (made on first use, in the app's loop).

    Fifty pages pressing start at once would otherwise be fifty threads running ORM code
    at once: they take turns on the GIL with the event loop, which then answers every poll
    late. Four threads do the same work (their writes are serialized anyway); the rest wait
    on the loop, which costs nothing.
    """
    state = request.app.state
    limiter = getattr(state, "participant_threads", None)
    if limiter is None:
        limiter = state.participant_threads = CapacityLimiter(4)
    return limiter


def reward_rows(reward: dict[str, Any]) -> list[dict[str, Any]]:
    """The learned weights as table rows with a bar length relative to the largest one."""
    theta = [float(w) for w in reward.get("theta") or []]
    names = list(reward.get("feature_names") or [])
    names += [f"feature {i + 1}" for i in range(len(names), len(theta))]
    top = max((abs(w) for w in theta), default=0.0) or 1.0
    return [
        {"name": n, "weight": w, "pct": round(100 * abs(w) / top, 1)}
        for n, w in zip(names, theta, strict=False)
    ]

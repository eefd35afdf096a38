"""A participant's pages (``/p/<token>``) and the JSON calls its page (and the bot) makes."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, JSONResponse
from pydantic import BaseModel
from sqlalchemy.engine import Engine

from app.deps import DbSession, templates
from app.services import flow, poll, protocol

router = APIRouter(tags=["participant"])


class AnswerIn(BaseModel):
    """A key pressed for a query: U / T / Y (evaluative) or 1 / 2 (preference)."""

    query_id: int
    key: str


@router.get("/p/{token}", response_class=HTMLResponse)
def participant_page(token: str, request: Request, db: DbSession) -> HTMLResponse:
    """The page the participant is on now (the server decides which)."""
    participant = flow.participant_by_token(db, token)
    _seen(request, participant)
    state = flow.participant_state(db, participant)
    study = participant.study
    context: dict[str, Any] = {
        "token": token,
        "study": study,
        "participant": participant,
        "state": state,
        "keys": protocol.KEYS[study.guidance],
        "task_name": protocol.TASKS.get(study.task, study.task),
    }
    if state["reward"]:
        context["reward_rows"] = reward_rows(state["reward"])
    if state["phase"] == "survey":
        context["questions"] = protocol.survey_questions(study.guidance, len(participant.trials))
        context["trials"] = participant.trials
        if study.guidance == "preference":  # question 2 asks about these (appendix 4.3)
            context["rewards"] = [
                reward_rows({"feature_names": t.feature_names, "theta": t.theta})
                for t in participant.trials
            ]
    return templates.TemplateResponse(request, f"participant/{state['phase']}.html", context)


def _seen(request: Request, participant: Any) -> None:
    """Tell the supervisor the participant is here (an away participant's robot pauses)."""
    trial = flow.current_trial(participant)
    supervisor = getattr(request.app.state, "supervisor", None)
    if trial is not None and supervisor is not None:
        supervisor.touch(trial.id)


@router.get("/p/{token}/api/state")
async def state(token: str, request: Request) -> dict[str, Any]:
    """Where the participant is: phase, trial progress, the query waiting for an answer.

    The page polls this every 0.35 s, so it is answered on the event loop by
    ``poll.read_state`` (two Core statements, no ORM session, no thread-pool hop), and is the
    same dict ``flow.participant_state`` gives. Its writes (a paused trial queued again, a
    query's ``shown_at``) may wait on SQLite's write lock, so they run in a thread, and are
    committed before the answer is sent, as a ``DbSession`` route's are.
    """
    engine = request.app.state.engine
    with engine.connect() as conn:
        answer_state, trial_id, writes = poll.read_state(conn, token)
    if writes:
        await run_in_threadpool(_apply_writes, engine, writes)
    supervisor = getattr(request.app.state, "supervisor", None)
    if trial_id is not None and supervisor is not None:
        supervisor.touch(trial_id)
    return JSONResponse(answer_state)


def _apply_writes(engine: Engine, writes: poll.Writes) -> None:
    """Commit a poll's writes on a connection of its own (runs in the thread pool)."""
    with engine.connect() as conn:
        poll.apply_writes(conn, writes)


@router.post("/p/{token}/api/start")
def start(token: str, db: DbSession) -> dict[str, Any]:
    """Leave the instructions; the first trial's robot starts."""
    participant = flow.participant_by_token(db, token)
    flow.start(db, participant)
    return flow.participant_state(db, participant)


@router.post("/p/{token}/api/answer")
def answer(token: str, body: AnswerIn, db: DbSession) -> dict[str, Any]:
    """Commit the key pressed for a query; the robot continues."""
    participant = flow.participant_by_token(db, token)
    response = flow.answer(db, participant, body.query_id, body.key)
    return {"query_id": body.query_id, "key": response.key, "answer": response.answer}


@router.post("/p/{token}/api/next")
def next_trial(token: str, db: DbSession) -> dict[str, Any]:
    """After a finished trial: the next trial, or the survey."""
    participant = flow.participant_by_token(db, token)
    flow.advance(db, participant)
    return flow.participant_state(db, participant)


@router.post("/p/{token}/api/survey")
def survey(token: str, body: flow.SurveySubmission, db: DbSession) -> dict[str, Any]:
    """Submit the post-completion survey (every rating at once) and finish."""
    participant = flow.participant_by_token(db, token)
    flow.submit_survey(db, participant, body)
    return flow.participant_state(db, participant)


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

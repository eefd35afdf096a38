"""The one builder of a participant's page state, whichever path read the rows.

``flow.participant_state`` (ORM objects) and ``poll.read_state`` (two Core statements on
the fast poll path) read the same facts in different ways; both hand them here as a
:class:`StateRows`, so what the page (and the bot) sees is built once. The guidance type
(``app.guidance``) says what its queries and results add (keys, features, the reward).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from app import guidance
from app.status import TrialStatus
from sim.catalog import ALL_TASKS

#: Trial states after which nothing more happens in the trial.
FINISHED = (TrialStatus.DONE, TrialStatus.FAILED)
#: Trial states in which its stored, unanswered query is shown and may be answered.
OPEN = (TrialStatus.RUNNING, TrialStatus.QUEUED, TrialStatus.PAUSED)


@dataclass(frozen=True)
class TrialRow:
    """The current trial as the page needs it (status after a poll's writes)."""

    position: int
    status: str
    steps_done: int
    budget: int


@dataclass(frozen=True)
class QueryRow:
    """The query waiting for the participant's answer."""

    id: int
    seq: int
    kind: str
    abstract_state: list[int] | None
    info: dict[str, Any] | None
    has_clip_b: bool


@dataclass(frozen=True)
class StateRows:
    """Everything the page state is made of, however it was read.

    phase: the page (``flow.view_of``); trial: None before and after the trials.
    asked, answered: the trial's query counts; latest: the id of its latest query with a
    clip; pending: its open query; reward: (theta, feature names) of a finished trial
    whose type shows the reward (:func:`wants_reward`).
    """

    token: str
    phase: str
    guidance: str
    task: str
    n_trials: int
    trial: TrialRow | None = None
    asked: int = 0
    answered: int = 0
    latest: int | None = None
    pending: QueryRow | None = None
    reward: tuple[list[float] | None, list[str] | None] | None = None


def wants_reward(guidance_name: str, status: str) -> bool:
    """Whether the page shows the learned reward of a trial in this status."""
    return status == TrialStatus.DONE and guidance.get(guidance_name).shows_reward


def clip_url(token: str, query_id: int, which: str = "a") -> str:
    """The participant-scoped address of a query clip."""
    return f"/p/{token}/clips/{query_id}/{which}.mp4"


def waiting_on(status: str, has_query: bool, task: str = "", guidance_name: str = "") -> str:
    """Who the trial waits for: the person, a free worker (queue), nobody, or the robot;
    "idle": the person's key, after a query they left unanswered too long (its worker
    stopped; ``flow.resume``).

    A queued evaluative trial of a real task waits for the robot arm ("arm": another
    participant's trial holds it, one trial per robot); a preference trial of one does not
    move the arm (its clips were recorded on it beforehand).
    """
    if has_query:
        return "person"
    if status == TrialStatus.IDLE:  # its query went unanswered too long: the person's key
        return "idle"
    if status == TrialStatus.QUEUED:
        entry = ALL_TASKS.get(task)
        acts = guidance.get(guidance_name).acts_in_task if guidance_name else True
        on_arm = entry is not None and entry.real and acts
        return "arm" if on_arm else "queue"
    if status in FINISHED:
        return "nobody"
    return "robot"


def latest_clip(rows: StateRows) -> str | None:
    """The robot's latest motion; while a query waits, that query's own (first) clip.

    (The page shows it only while no query waits; a catch query is never the robot's
    latest motion, so pointing elsewhere then would tell it from the learner's queries.)
    """
    latest = rows.pending.id if rows.pending is not None else rows.latest
    return clip_url(rows.token, latest) if latest else None


def build(rows: StateRows) -> dict[str, Any]:
    """What the participant's page shows now."""
    kind = guidance.get(rows.guidance)
    state: dict[str, Any] = {
        "phase": rows.phase,
        "guidance": rows.guidance,
        "task": rows.task,
        "n_trials": rows.n_trials,
        "trial": None,
        "query": None,
        "reward": None,
    }
    trial = rows.trial
    if trial is None:
        return state
    state["trial"] = {
        "number": trial.position + 1,
        "status": trial.status,
        "steps_done": trial.steps_done,
        "budget": trial.budget,
        "unit": kind.budget_unit,
        "queries_asked": rows.asked,
        "queries_answered": rows.answered,
        "waiting_on": waiting_on(trial.status, rows.pending is not None, rows.task, rows.guidance),
        "latest_clip": latest_clip(rows),
        "error": "the robot could not finish this trial"
        if trial.status == TrialStatus.FAILED
        else None,
    }
    query = rows.pending
    if query is not None:
        clips = [clip_url(rows.token, query.id, "a")]
        if query.has_clip_b:
            clips.append(clip_url(rows.token, query.id, "b"))
        state["query"] = {
            "id": query.id,
            "seq": query.seq,
            "kind": query.kind,
            "clips": clips,
            "keys": [k.key for k in kind.keys],
            "abstract_state": query.abstract_state,
            "hint": (query.info or {}).get("hint"),
            "features": kind.query_features(query.info),
        }
    if rows.reward is not None:
        theta, names = rows.reward
        state["reward"] = {"feature_names": names or [], "theta": theta or []}
    return state

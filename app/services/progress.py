"""Live progress of a study for the experimenter's dashboard (polled as JSON)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.models import Study, Trial
from app.services import flow, recruit
from app.services.catch import catch_score
from app.status import Phase, TrialStatus


def study_progress(db: Session, study: Study, base_url: str) -> dict[str, Any]:
    """Per participant: phase, current trial and condition, steps, queries, who is waited on."""
    labels = {c.index: c.label for c in study.conditions}
    people = []
    for p in study.participants:
        view = flow.view_of(p)
        trial = flow.current_trial(p)
        entry: dict[str, Any] = {
            "id": p.id,
            "number": p.number + 1,
            "link": f"{base_url.rstrip('/')}/p/{p.token}",
            "order": [labels[i] for i in p.order],
            "phase": view,
            "trial": None,
            "trials_done": sum(1 for t in p.trials if t.status == TrialStatus.DONE),
            "external_id": p.external_id,
            "catch": _catch(p.trials),
        }
        if trial is not None:
            asked = len(trial.queries)
            answered = sum(1 for q in trial.queries if q.response is not None)
            if trial.status == TrialStatus.QUEUED:
                waiting = "queue"
            elif trial.status == TrialStatus.PAUSED:
                waiting = "away"
            elif trial.status == TrialStatus.IDLE:
                waiting = "idle"
            elif trial.status == TrialStatus.RUNNING and answered < asked:
                waiting = "person"
            elif trial.status == TrialStatus.RUNNING:
                waiting = "robot"
            else:
                waiting = "person" if view == Phase.TRIAL_DONE else "-"
            entry["trial"] = {
                "number": trial.position + 1,
                "condition": trial.condition.label,
                "status": trial.status,
                "steps_done": trial.steps_done,
                "budget": trial.condition.budget,
                "queries_asked": asked,
                "queries_answered": answered,
                "waiting_on": waiting,
                "restarts": trial.restarts,
            }
        people.append(entry)
    counts: dict[str, int] = {}
    for entry in people:
        counts[entry["phase"]] = counts.get(entry["phase"], 0) + 1
    return {
        "study": study.id,
        "participants": people,
        "counts": counts,
        "learners": running_learners(db),
        "recruitment": {
            "link": recruit.public_link(base_url, study),
            "recruited": recruit.recruited_count(db, study),
            "cap": recruit.cap_of(study),
        },
    }


def running_learners(db: Session) -> dict[str, Any]:
    """How many trial learners run now (all studies: they share the CPUs), and where."""
    rows = db.execute(
        select(Trial.worker_node, func.count())
        .where(Trial.status == "running")
        .group_by(Trial.worker_node)
    ).all()
    where = {(node or "starting"): int(n) for node, n in rows}
    return {"running": sum(where.values()), "where": dict(sorted(where.items()))}


def _catch(trials: list) -> dict[str, Any] | None:
    """A participant's catch queries: answered, correct, accuracy (None if they had none)."""
    score = catch_score(trials)
    if not score.asked:
        return None
    return {"answered": score.answered, "correct": score.correct, "accuracy": score.accuracy}

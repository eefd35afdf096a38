"""Live progress of a study for the experimenter's dashboard (polled as JSON)."""

from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session

from app.models import Study
from app.services import flow, recruit
from app.services.catch import catch_score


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
            "trials_done": sum(1 for t in p.trials if t.status == "done"),
            "external_id": p.external_id,
            "catch": _catch(p.trials),
        }
        if trial is not None:
            asked = len(trial.queries)
            answered = sum(1 for q in trial.queries if q.response is not None)
            if trial.status == "queued":
                waiting = "queue"
            elif trial.status == "paused":
                waiting = "away"
            elif trial.status == "running" and answered < asked:
                waiting = "person"
            elif trial.status == "running":
                waiting = "robot"
            else:
                waiting = "person" if view == "trial_done" else "-"
            entry["trial"] = {
                "number": trial.position + 1,
                "condition": trial.condition.label,
                "status": trial.status,
                "steps_done": trial.steps_done,
                "total_steps": trial.total_steps,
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
        "recruitment": {
            "link": recruit.public_link(base_url, study),
            "recruited": recruit.recruited_count(db, study),
            "cap": recruit.cap_of(study),
        },
    }


def _catch(trials: list) -> dict[str, Any] | None:
    """A participant's catch queries: answered, correct, accuracy (None if they had none)."""
    score = catch_score(trials)
    if not score.asked:
        return None
    return {"answered": score.answered, "correct": score.correct, "accuracy": score.accuracy}

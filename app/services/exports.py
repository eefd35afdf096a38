"""CSV exports, one tidy row per record with study / participant / order / trial / condition.

- ``survey``: one row per survey answer (ratings E, I, C per trial; the comment).
- ``responses``: one row per query (answered or not): query id, shown / answered times,
  key and answer, the learner step and the abstract state of the query, the clip's
  SHA-256, and for a catch query (``catch``) the expected answer and whether it was met.
- ``trials``: one row per trial: T (total training time, s), NFC (no-feedback count),
  queries asked / answered, the condition's parameters (``params``, JSON: k, c, p,
  lambda, ...), final return and success, learned theta (preference), catch queries.
  T ends when the learner reached its budget; the final return and success of an
  evaluative trial come from the policy evaluation its worker runs after that (empty for
  a few seconds after the trial finished, or if that evaluation failed; one cut short is
  run again, ``trial.evaluation_pending``).

Every row also carries the participant's recruiter id (``external_id``), their catch
accuracy over all trials (``catch_accuracy``, empty without catch queries) and the
provenance of its trial: ``code_version`` (package version and git commit that ran it),
``learner_seed`` and ``checkpoint_sha256`` (its final checkpoint). ``study.json``
(:func:`app.services.studies.study_document`) holds the study's configuration.

Text cells a spreadsheet would run as formulas are neutralised (``csv_safe``).
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterable
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app import guidance
from app.core.errors import Invalid
from app.models import Participant, Study, SurveyAnswer, Trial, as_utc
from app.services.catch import catch_score
from app.services.csv_safe import safe_row
from app.services.studies import condition_params, trial_seed

EXPORTS = ("survey", "responses", "trials")


def _iso(moment: Any) -> str:
    moment = as_utc(moment)
    return moment.isoformat() if moment else ""


def _order_labels(participant: Participant) -> str:
    labels = {c.index: c.label for c in participant.study.conditions}
    return "|".join(labels[i] for i in participant.order)


def _base(participant: Participant, trial: Trial | None) -> dict[str, Any]:
    score = catch_score(participant.trials)
    ran = trial or next((t for t in participant.trials if t.code_version), None)
    row: dict[str, Any] = {
        "study": participant.study.name,
        "study_id": participant.study_id,
        "participant": participant.number + 1,
        "participant_id": participant.id,
        "external_id": participant.external_id or "",
        "order": _order_labels(participant),
        "trial": trial.position + 1 if trial else "",
        "condition": trial.condition.label if trial else "",
        "algo": trial.condition.algo if trial else "",
        "catch_accuracy": _round(score.accuracy),
        "code_version": (ran.code_version or "") if ran else "",
        "learner_seed": trial_seed(trial) if trial else "",
        "checkpoint_sha256": (trial.checkpoint_sha256 or "") if trial else "",
    }
    return row


def _round(value: float | None) -> float | str:
    return "" if value is None else round(value, 4)


def _participants(db: Session, study_id: int | None) -> Iterable[Participant]:
    stmt = select(Participant).join(Study).order_by(Study.id, Participant.number)
    if study_id is not None:
        stmt = stmt.where(Participant.study_id == study_id)
    return db.scalars(stmt)


def survey_rows(db: Session, study_id: int | None = None) -> list[dict[str, Any]]:
    """One row per survey answer."""
    rows = []
    for p in _participants(db, study_id):
        answers = db.scalars(
            select(SurveyAnswer)
            .where(SurveyAnswer.participant_id == p.id)
            .order_by(SurveyAnswer.id)
        )
        for a in answers:
            row = _base(p, a.trial)
            row.update(
                question=a.question,
                value=a.value if a.value is not None else "",
                text=a.text or "",
                answered_at=_iso(a.answered_at),
            )
            rows.append(row)
    return rows


def response_rows(db: Session, study_id: int | None = None) -> list[dict[str, Any]]:
    """One row per query with its response (empty answer columns while unanswered)."""
    rows = []
    for p in _participants(db, study_id):
        for t in p.trials:
            for q in t.queries:
                row = _base(p, t)
                r = q.response
                row.update(
                    query_id=q.id,
                    query_seq=q.seq + 1,
                    kind=q.kind,
                    step=q.step,
                    created_at=_iso(q.created_at),
                    shown_at=_iso(q.shown_at),
                    answered_at=_iso(r.answered_at) if r else "",
                    key=r.key if r else "",
                    answer=r.answer if r else "",
                    abstract_state="".join(str(int(v)) for v in q.abstract_state or []),
                    clip_sha256=q.clip_sha256 or "",
                    clip_sha256_b=q.clip_sha256_b or "",
                    catch=int(bool(q.catch)),
                    expected_answer=q.expected_answer if q.catch else "",
                    correct=_correct(q) if q.catch and r else "",
                )
                rows.append(row)
    return rows


def _correct(query: Any) -> int:
    return int(query.response.answer == query.expected_answer)


def trial_metrics(trial: Trial) -> dict[str, Any]:
    """T, NFC, query counts and outcomes of one trial (catch queries counted apart)."""
    started, finished = as_utc(trial.started_at), as_utc(trial.finished_at)
    real = [q for q in trial.queries if not q.catch]
    answered = [q.response for q in real if q.response is not None]
    score = catch_score([trial])
    study = trial.condition.study
    return {
        "status": trial.status,
        "T_seconds": round((finished - started).total_seconds(), 3) if started and finished else "",
        "NFC": guidance.get(study.guidance).no_feedback_count([r.answer for r in answered]),
        "queries": len(real),
        "answered": len(answered),
        "catch_queries": score.asked,
        "catch_correct": score.correct,
        "trial_catch_accuracy": _round(score.accuracy),
        "steps": trial.steps_done,
        "budget": trial.condition.budget,
        "params": json.dumps(condition_params(trial.condition), sort_keys=True),
        "final_return": trial.final_return if trial.final_return is not None else "",
        "final_success": trial.final_success if trial.final_success is not None else "",
        "theta": json.dumps(trial.theta) if trial.theta is not None else "",
        "feature_names": json.dumps(trial.feature_names) if trial.feature_names else "",
        "restarts": trial.restarts,
    }


def trial_rows(db: Session, study_id: int | None = None) -> list[dict[str, Any]]:
    """One row per trial with its metrics."""
    rows = []
    for p in _participants(db, study_id):
        for t in p.trials:
            row = _base(p, t)
            row.update(trial_metrics(t))
            rows.append(row)
    return rows


_BUILDERS = {"survey": survey_rows, "responses": response_rows, "trials": trial_rows}

#: The study / participant / trial columns that begin every export's rows (``_base``).
BASE_COLUMNS = (
    "study",
    "study_id",
    "participant",
    "participant_id",
    "external_id",
    "order",
    "trial",
    "condition",
    "algo",
    "catch_accuracy",
    "code_version",
    "learner_seed",
    "checkpoint_sha256",
)

_EMPTY_HEADERS = {
    "survey": [
        *BASE_COLUMNS,
        "question",
        "value",
        "text",
        "answered_at",
    ],
    "responses": [
        *BASE_COLUMNS,
        "query_id",
        "query_seq",
        "kind",
        "step",
        "created_at",
        "shown_at",
        "answered_at",
        "key",
        "answer",
        "abstract_state",
        "clip_sha256",
        "clip_sha256_b",
        "catch",
        "expected_answer",
        "correct",
    ],
    "trials": [
        *BASE_COLUMNS,
        "status",
        "T_seconds",
        "NFC",
        "queries",
        "answered",
        "catch_queries",
        "catch_correct",
        "trial_catch_accuracy",
        "steps",
        "budget",
        "params",
        "final_return",
        "final_success",
        "theta",
        "feature_names",
        "restarts",
    ],
}


def export_csv(db: Session, what: str, study_id: int | None = None) -> str:
    """The CSV text of export ``what`` (one study, or all)."""
    if what not in _BUILDERS:
        raise Invalid(f"unknown export {what!r}; choose one of {', '.join(EXPORTS)}")
    rows = _BUILDERS[what](db, study_id)
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=_EMPTY_HEADERS[what], lineterminator="\n")
    writer.writeheader()
    writer.writerows(safe_row(row) for row in rows)  # no cell a spreadsheet would run
    return out.getvalue()

"""A study of the server as one long table for the analysis, built from the server's exports.

One row per participant and trial: ``participant``, ``condition`` (the label, e.g. "EF-50%"),
``position`` (trial 1, 2, 3), ``T`` (total training time, s), ``NFC``, ``E``, ``I``, ``C``
(survey ratings) and the other numeric trial metrics (``queries``, ``answered``, ``steps``,
``final_return``, ``final_success``). The values come from ``app.services.exports``
(``trial_rows``, ``survey_rows``), the same numbers as the CSV downloads. A trial that is
not done has no T/NFC; a rating not given is empty; so an unfinished participant is
excluded by the analysis with the reason, to which ``participant_context`` adds where the
participant is ("phase trial, 1 of 3 trials done").

A trial whose final policy evaluation is still running (``evaluation_pending``: the worker
stores ``final_return`` / ``final_success`` a few seconds after the trial is done) has those
two cells empty; its participant's context says so. ``wait_for_evaluations`` waits until
a study has none running (``dualguide analyze --wait``).

The report of ``analyse_study`` lists each participant left out of some measure once, by
kind (``Report.left_out``): below catch accuracy, evaluation pending (out of the final
policy's metrics only, while its evaluation runs), or incomplete.

``min_catch``: participants whose catch-query accuracy (``catch_accuracy`` of the exports)
is below it are left out, with that reason; participants without answered catch queries
are kept.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import pandas as pd
from sqlalchemy.orm import Session

from app.analysis.complete_cases import AnalysisInputError
from app.analysis.repeated_measures import Correction
from app.analysis.report import LeftOut, Report, analyse
from app.contracts.measures import Measure, measure_for

TRIAL_METRICS = ("queries", "answered", "steps", "final_return", "final_success")
"""Numeric trial metrics besides T and NFC that can be analysed on request."""

LOWER_IS_BETTER = {"queries", "answered", "steps"}

EVALUATED = ("final_return", "final_success")
"""The metrics a done trial's final policy evaluation stores after the trial is done."""


@dataclass
class StudyData:
    """The long table of one study and what the analysis needs to know about it."""

    name: str
    guidance: str
    conditions: list[str]
    participants: list[str]
    table: pd.DataFrame
    context: dict[str, str]
    #: participants left out for their catch accuracy (``load_study(min_catch=...)``)
    catch_excluded: list[str] = field(default_factory=list)
    #: per participant, the trial numbers whose final evaluation is still running
    pending: dict[str, list[int]] = field(default_factory=dict)

    @property
    def measures(self) -> tuple[Measure, ...]:
        """The appendix's measures for this study's guidance type."""
        from app import guidance

        return guidance.get(self.guidance).measures


def load_study(db: Session, study_id: int, min_catch: float | None = None) -> StudyData:
    """Read study ``study_id`` into a StudyData (its trial metrics and survey ratings),
    without the participants whose catch accuracy is below ``min_catch``."""
    from app.services.exports import survey_rows, trial_rows
    from app.services.studies import get_study

    study = get_study(db, study_id)
    trials = pd.DataFrame(trial_rows(db, study.id))
    survey = pd.DataFrame(survey_rows(db, study.id))
    columns = ["participant", "condition", "position", "status"]
    table = pd.DataFrame(columns=columns)
    if len(trials):
        table = trials.rename(columns={"trial": "position", "T_seconds": "T"})
        done = table["status"] == "done"
        for metric in ("T", "NFC", *TRIAL_METRICS):
            values = pd.to_numeric(table[metric].replace("", None), errors="coerce")
            table[metric] = values.where(done)
        table = table[[*columns, "T", "NFC", *TRIAL_METRICS]]
    if len(survey):
        ratings = survey[survey["question"].isin(["E", "I", "C"])]
        ratings = ratings.assign(value=pd.to_numeric(ratings["value"], errors="coerce"))
        wide = ratings.pivot_table(
            index=["participant", "trial"], columns="question", values="value", aggfunc="last"
        ).reset_index()
        wide = wide.rename(columns={"trial": "position"})
        wide.columns.name = None
        table = table.merge(wide, on=["participant", "position"], how="left")
    for q in ("E", "I", "C"):
        if q not in table:
            table[q] = float("nan")
    table["participant"] = table["participant"].astype(str)
    context = {
        str(p.number + 1): (
            f"phase {p.phase}, {sum(t.status == 'done' for t in p.trials)} of "
            f"{len(study.conditions)} trials done{_evaluations_pending(p.trials)}"
        )
        for p in study.participants
    }
    pending = {
        str(p.number + 1): numbers
        for p in study.participants
        if (numbers := [t.position + 1 for t in p.trials if _evaluating(t)])
    }
    excluded = []
    if min_catch is not None:
        from app.services.catch import catch_score

        for p in study.participants:
            accuracy = catch_score(p.trials).accuracy
            if accuracy is not None and accuracy < min_catch:
                excluded.append(str(p.number + 1))
                context[str(p.number + 1)] = f"catch accuracy {accuracy:.0%} below {min_catch:.0%}"
        table = table[~table["participant"].isin(excluded)]
    return StudyData(
        name=study.name,
        guidance=study.guidance,
        conditions=[c.label for c in study.conditions],
        participants=[str(p.number + 1) for p in study.participants],
        table=table.reset_index(drop=True),
        context=context,
        catch_excluded=excluded,
        pending=pending,
    )


def _evaluating(trial) -> bool:  # noqa: ANN001 (a Trial)
    """Whether a trial is done and its final evaluation still running."""
    return trial.status == "done" and bool(trial.evaluation_pending)


def _evaluations_pending(trials: list) -> str:
    """The context's note on done trials whose final policy is still being evaluated
    (", the final evaluation of trial 2 still running ..."): its worker stores
    ``final_return`` / ``final_success`` a few seconds after the trial is done, and an
    analysis of those metrics run meanwhile leaves the participant out; this says why."""
    pending = [t.position + 1 for t in trials if _evaluating(t)]
    if not pending:
        return ""
    which = ", ".join(str(k) for k in pending)
    return (
        f", the final evaluation of trial{'s' * (len(pending) > 1)} {which} still running "
        "(final_return / final_success come when it ends)"
    )


def analyse_study(
    data: StudyData,
    *,
    extra: list[str] | tuple[str, ...] = (),
    correction: Correction = "holm",
    alpha: float = 0.05,
) -> Report:
    """The study's report: the appendix measures, any ``extra`` columns, and order checks.

    Condition labels are shown with "_" as a space ("random_fragment" reads "random
    fragment", as in appendix 4.4).
    """
    unknown = [c for c in extra if c not in data.table.columns]
    if unknown:
        raise AnalysisInputError(
            f"no column {', '.join(map(repr, unknown))} in the study; numeric columns are: "
            + ", ".join(["T", "NFC", "E", "I", "C", *TRIAL_METRICS])
        )
    known = {m.column for m in data.measures}
    measures = list(data.measures) + [
        measure_for(c, lower_is_better=c in LOWER_IS_BETTER) for c in extra if c not in known
    ]
    report = analyse(
        data.table,
        measures,
        "condition",
        "participant",
        position="position",
        conditions=data.conditions,
        expected_subjects=data.participants,
        correction=correction,
        alpha=alpha,
        title=data.name,
        labels={c: c.replace("_", " ") for c in data.conditions},
    )
    report.left_out = left_out(data, report)
    report.pending_evaluations = sum(len(n) for n in data.pending.values())
    for result in [*report.analyses, *(c.analysis for c in report.order_checks)]:
        result.exclusions = [
            replace(e, reason=f"{e.reason} ({data.context[e.subject]})")
            if e.subject in data.context
            else e
            for e in result.exclusions
        ]
    return report


def left_out(data: StudyData, report: Report) -> list[LeftOut]:
    """Each participant left out of some measure of ``report``, once, with the kind of reason
    (before the context is added to the measures' own exclusion reasons)."""
    measures: dict[str, list[str]] = {}
    for result in report.analyses:
        for e in result.exclusions:
            measures.setdefault(e.subject, []).append(result.measure.key)
    out = []
    for subject, keys in measures.items():
        if subject in data.catch_excluded:
            why, detail = "below catch accuracy", data.context[subject]
        elif subject in data.pending and set(keys) <= set(EVALUATED):
            trials = data.pending[subject]
            which = ", ".join(map(str, trials))
            why = "evaluation pending"
            detail = f"the final evaluation of trial{'s' * (len(trials) > 1)} {which} still running"
        else:
            why, detail = "incomplete", data.context.get(subject, "no data")
        out.append(LeftOut(subject, why, detail, tuple(keys)))
    return sorted(out, key=lambda o: (_number(o.subject), o.subject))


def _number(subject: str) -> int:
    return int(subject) if subject.isdigit() else 1 << 30


def pending_evaluations(db: Session, study_id: int) -> int:
    """How many done trials of the study have their final evaluation still running."""
    from sqlalchemy import func, select

    from app.models import Participant, Trial

    return int(
        db.scalar(
            select(func.count())
            .select_from(Trial)
            .join(Participant, Participant.id == Trial.participant_id)
            .where(
                Participant.study_id == study_id,
                Trial.status == "done",
                Trial.evaluation_pending.is_(True),
            )
        )
        or 0
    )


def wait_for_evaluations(
    sessions: Callable[[], Session],
    study_id: int,
    timeout_s: float,
    every_s: float = 1.0,
    say: Callable[[int], None] | None = None,
) -> int:
    """Poll until no final evaluation of the study runs, at most ``timeout_s``; how many
    still run (0: none). ``say(n)`` is told each new count while there are some."""
    deadline = time.monotonic() + timeout_s
    told = None
    while True:
        with sessions() as db:
            left = pending_evaluations(db, study_id)
        if left and left != told and say is not None:
            say(left)
        told = left
        if not left or time.monotonic() >= deadline:
            return left
        time.sleep(min(every_s, max(0.0, deadline - time.monotonic())))


def analyse_study_dir(
    data_dir: Path,
    study: str,
    *,
    extra: list[str] | tuple[str, ...] = (),
    correction: Correction = "holm",
    alpha: float = 0.05,
    wait_s: float = 0.0,
    say: Callable[[int], None] | None = None,
) -> Report:
    """``dualguide analyze --data-dir D --study S``: open the server's database and analyse S.

    wait_s: first wait up to this long for the study's final evaluations still running
    (``wait_for_evaluations``; ``say(n)``: told how many are left).
    """
    from app.core.config import Settings
    from app.core.errors import StudyError
    from app.db import make_engine, make_sessionmaker
    from app.services.studies import find_study

    if not Path(data_dir).is_dir():
        raise FileNotFoundError(f"no data folder {data_dir}")
    url = Settings(data_dir=Path(data_dir)).database_url
    if not url:
        database = Path(data_dir) / "dualguide.db"
        if not database.is_file():
            raise FileNotFoundError(f"no study database {database} (run the server first)")
        url = f"sqlite:///{database.resolve()}"
    engine = make_engine(url)
    try:
        sessions = make_sessionmaker(engine)
        with sessions() as db:
            try:
                found = find_study(db, study)
            except StudyError as error:
                raise AnalysisInputError(error.message) from error
            study_id = found.id
        if wait_s > 0:
            wait_for_evaluations(sessions, study_id, wait_s, say=say)
        with sessions() as db:
            data = load_study(db, study_id)
    finally:
        engine.dispose()
    return analyse_study(data, extra=extra, correction=correction, alpha=alpha)

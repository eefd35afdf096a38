"""The study analysis page (experimenter only) and its statistics CSV.

GET /admin/studies/{id}/analysis                 tables, sentences and charts per measure
GET /admin/studies/{id}/analysis/statistics.csv  every statistic as one tidy CSV
Both take ``?correction=holm|bonferroni|none`` (the post-hoc p correction, default Holm),
``?extra=COLUMN`` (repeatable) for further numeric trial metrics (final_return, ...) and
``?min_catch=0.8`` (leave out participants whose catch-query accuracy is below it).
The page lists the participants left out and why; while final evaluations of the study's
done trials still run, it says how many and reloads itself every ``REFRESH_S`` seconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Literal
from urllib.parse import urlencode

from fastapi import APIRouter, Depends, HTTPException, Query, Request
from fastapi.responses import HTMLResponse, Response

from app.deps import DbSession, LoggedIn, templates
from app.services.access import study_for
from app.services.csv_safe import safe_frame

if TYPE_CHECKING:  # pingouin/pandas load on the first analysis request, not at server start
    from app.analysis.report import Report
    from app.analysis.study_data import StudyData

router = APIRouter(tags=["analysis"])

#: how often the analysis page reloads itself while final evaluations still run
REFRESH_S = 10

CorrectionParam = Literal["holm", "bonferroni", "none"]
ExtraParam = Annotated[list[str], Query(description="further numeric columns to analyse")]
MinCatchParam = Annotated[
    float | None, Query(ge=0, le=1, description="exclude participants below this catch accuracy")
]


@dataclass(frozen=True)
class AnalysisOptions:
    """The query parameters both routes take (see the module doc)."""

    correction: CorrectionParam
    extra: list[str]
    min_catch: float | None

    def query(self) -> str:
        """The options as a query string, for the page's links."""
        return urlencode(
            [
                ("correction", self.correction),
                *(("extra", e) for e in self.extra),
                *([("min_catch", self.min_catch)] if self.min_catch is not None else []),
            ]
        )


def analysis_options(
    correction: CorrectionParam = "holm",
    extra: ExtraParam = [],  # noqa: B006 (FastAPI copies the default)
    min_catch: MinCatchParam = None,
) -> AnalysisOptions:
    return AnalysisOptions(correction, list(extra), min_catch)


Options = Annotated[AnalysisOptions, Depends(analysis_options)]


def _analysed(
    study_id: int,
    options: Options,
    db: DbSession,
    user: LoggedIn,
) -> tuple[StudyData, Report]:
    """The study's data and its analysis by ``options`` (404 for another's study)."""
    from app.analysis.complete_cases import AnalysisInputError
    from app.analysis.study_data import analyse_study, load_study

    study_for(db, study_id, user)
    data = load_study(db, study_id, min_catch=options.min_catch)
    try:
        return data, analyse_study(data, extra=options.extra, correction=options.correction)
    except AnalysisInputError as error:
        raise HTTPException(status_code=422, detail=str(error)) from error


#: the study's data and analysis, as a route's dependency
Analysed = Annotated[tuple, Depends(_analysed)]


@router.get("/admin/studies/{study_id}/analysis", response_class=HTMLResponse)
def analysis_page(
    request: Request,
    study_id: int,
    options: Options,
    analysed: Analysed,
    user: LoggedIn,
) -> HTMLResponse:
    """The repeated-measures ANOVA of every measure of one study, as in appendix 4.2/4.4."""
    from app.analysis.study_data import TRIAL_METRICS
    from app.analysis.view import report_view

    data, report = analysed
    context = {
        "user": user,
        "study_id": study_id,
        "study": data,
        "correction": options.correction,
        "extra": options.extra,
        "metrics": TRIAL_METRICS,
        "min_catch": options.min_catch,
        "catch_excluded": data.catch_excluded,
        "left_out": report.left_out,
        "pending_evaluations": report.pending_evaluations,
        "refresh_s": REFRESH_S,
        "query": options.query(),
        **report_view(report),
    }
    return templates.TemplateResponse(request, "analysis.html", context)


@router.get("/admin/studies/{study_id}/analysis/statistics.csv")
def statistics_csv(study_id: int, analysed: Analysed) -> Response:
    """The statistics of the analysis page as CSV (one row per test, pair, descriptive, exclusion)."""
    _, report = analysed
    text = safe_frame(report.statistics_frame()).to_csv(index=False)
    return Response(
        text,
        media_type="text/csv; charset=utf-8",
        headers={"Content-Disposition": f'attachment; filename="study{study_id}-statistics.csv"'},
    )

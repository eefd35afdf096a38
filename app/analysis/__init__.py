"""Study analysis: repeated-measures ANOVA per measure, post-hoc tests, appendix-style sentences.

Public interface:
- ``analyse(data, measures, within, subject, position=None, ...) -> Report``: every measure of
  a long-format table (one row per participant and condition), optionally with order checks;
  ``Report.sentences()``, ``Report.statistics_frame()`` (the statistics CSV).
- ``analyse_measure`` (one measure), ``order_check`` (one measure by trial position).
- ``EVALUATIVE_MEASURES`` (T, NFC, E, I, C), ``PREFERENCE_MEASURES`` (E, I, C), ``measure_for``.
- ``format_p`` (APA p), ``describe`` / ``bullet`` (the sentences).
"""

from app.analysis.complete_cases import AnalysisInputError, Exclusion
from app.analysis.measures import (
    EVALUATIVE_MEASURES,
    PREFERENCE_MEASURES,
    Measure,
    measure_for,
)
from app.analysis.order_check import OrderCheck, order_check
from app.analysis.pformat import format_p
from app.analysis.repeated_measures import MeasureAnalysis, analyse_measure
from app.analysis.report import Report, analyse
from app.analysis.sentences import bullet, describe

__all__ = [
    "EVALUATIVE_MEASURES",
    "PREFERENCE_MEASURES",
    "AnalysisInputError",
    "Exclusion",
    "Measure",
    "MeasureAnalysis",
    "OrderCheck",
    "Report",
    "analyse",
    "analyse_measure",
    "bullet",
    "describe",
    "format_p",
    "measure_for",
    "order_check",
]

"""Study analysis: repeated-measures ANOVA per measure, post-hoc tests, appendix-style sentences.

Public interface:
- ``analyse(data, measures, within, subject, position=None, ...) -> Report``: every measure of
  a long-format table (one row per participant and condition), optionally with order checks;
  ``Report.sentences()``, ``Report.statistics_frame()`` (the statistics CSV).
- ``analyse_measure`` (one measure), ``order_check`` (one measure by trial position).
- ``EVALUATIVE_MEASURES`` (T, NFC, E, I, C), ``PREFERENCE_MEASURES`` (E, I, C), ``measure_for``.
- ``format_p`` (APA p), ``describe`` / ``bullet`` (the sentences).
"""

from importlib import import_module
from typing import Any

# Names are loaded on first use (PEP 562): the statistics stack (pandas, pingouin,
# statsmodels) takes seconds to import, and the server's light modules (the guidance
# types read ``app.contracts.measures``) must not pay it at start-up.
_WHERE = {
    "AnalysisInputError": "complete_cases",
    "Exclusion": "complete_cases",
    "EVALUATIVE_MEASURES": "measures",
    "PREFERENCE_MEASURES": "measures",
    "Measure": "measures",
    "measure_for": "measures",
    "OrderCheck": "order_check",
    "order_check": "order_check",
    "format_p": "pformat",
    "MeasureAnalysis": "repeated_measures",
    "analyse_measure": "repeated_measures",
    "Report": "report",
    "analyse": "report",
    "bullet": "sentences",
    "describe": "sentences",
}


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"app.analysis.{_WHERE[name]}"), name)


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

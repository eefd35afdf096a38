"""Bar charts of one measure: the mean per condition with standard-error bars (matplotlib, Agg).

The error bars are ±1 standard error of the mean over the participants that enter the
ANOVA (the excluded ones are not drawn); each participant's value is drawn as a dot on
its bar so that the spread and the pairing are visible with a handful of participants.
"""

from __future__ import annotations

import base64
import io
import math

import matplotlib

matplotlib.use("Agg")

from matplotlib.figure import Figure  # noqa: E402  (after the backend is chosen)

from app.analysis.repeated_measures import MeasureAnalysis  # noqa: E402


def bar_chart_png(result: MeasureAnalysis) -> bytes:
    """A PNG of the condition means of ``result`` with SE bars and a dot per participant."""
    figure = Figure(figsize=(4.2, 3.0), dpi=100, layout="constrained")
    ax = figure.add_subplot()
    names = [result.label(s.condition) for s in result.summaries]
    means = [s.mean if math.isfinite(s.mean) else 0.0 for s in result.summaries]
    errors = [s.sem if math.isfinite(s.sem) else 0.0 for s in result.summaries]
    xs = list(range(len(names)))
    ax.bar(xs, means, yerr=errors, capsize=6, color="#2f6fde", alpha=0.8, edgecolor="#1d4fb0")
    for x, s in zip(xs, result.summaries, strict=True):
        points = result.values.get(s.condition, [])
        if points:
            offsets = [(i - (len(points) - 1) / 2) * 0.04 for i in range(len(points))]
            ax.scatter([x + o for o in offsets], points, s=12, color="#1d2330", zorder=3)
    ax.set_xticks(xs, names)
    ax.set_ylabel(result.measure.label)
    ax.set_title(f"{result.measure.label} (mean \u00b1 SE, n = {result.n_subjects})", fontsize=10)
    ax.spines[["top", "right"]].set_visible(False)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return buffer.getvalue()


def data_uri(png: bytes) -> str:
    """A PNG as a ``data:`` URI for an inline <img>."""
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")

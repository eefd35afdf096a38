"""Where the server benchmarks put their figures: ``bench/results.json`` and BENCHMARKS.md.

``update_results`` merges keys into ``bench/results.json``. ``write_rows(key, rows)``
keeps a bench's table rows (under ``_rows`` in the same file) and re-renders the
``server`` section of BENCHMARKS.md from all stored rows, so each script can be rerun
alone and the section stays whole. Only the text between ``<!-- section:server -->``
and ``<!-- /section:server -->`` is ever rewritten. Rows that start with ``| `` go into
the section's one table; a key whose rows start otherwise (a title, its own table) is a
block of its own after it. The notes under ``_notes`` say how to read the figures; they
are wrapped at ``WIDTH`` columns (table lines are kept whole).
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import textwrap
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results.json"
BENCHMARKS = ROOT / "BENCHMARKS.md"
BEGIN, END = "<!-- section:server -->", "<!-- /section:server -->"

# rows of the section, in this order; a bench may add rows under other keys (shown last)
ORDER = [
    "participant_wait_before",
    "participant_wait_after",
    "participant_wait_profile",
    "api_load",
    "api_load_push",
    "api_load_postgresql",
    "clips",
    "fuzz",
]
WIDTH = 92

HEADER = """## Study server

Figures of `bench/` against a loopback server (`dualguide serve` in a subprocess, SQLite in
a temporary data folder unless a row says otherwise), rendered by `bench/report.py` from
`bench/results.json`; rerunning a bench replaces its rows. Targets (DESIGN.md, "Targets"):
a key press to the next clip playing p95 <= 0.3 s in a real browser, Continue to the next
trial's first clip <= 1 s, the first trial after the server starts <= 5 s; 50 concurrent
scripted participants get 0 errors at p99 <= 50 ms, on SQLite and on PostgreSQL; clips
render and encode >= 2x faster than they play; fuzzing finds no 5xx. The HTTP bench's own
figure (answer to the next clip playable, minus the robot's motion it shows) has the
target p95 <= 0.5 s. The machine is shared: other work may run on the same 2 cores.

| What | Measure | Figure | Target | Result | Command | Machine |
|---|---|---|---|---|---|---|"""


def machine() -> str:
    """A short description of this machine (cores, CPU model)."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{os.cpu_count()} cores, {model}, no GPU"


def commit() -> str:
    """The current git commit (short), or '?'."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        )
        return out.stdout.strip() or "?"
    except OSError:
        return "?"


def load_results() -> dict[str, Any]:
    """The stored results (empty when none)."""
    try:
        return json.loads(RESULTS.read_text())
    except (OSError, ValueError):
        return {}


def update_results(values: dict[str, Any]) -> dict[str, Any]:
    """Merge ``values`` into bench/results.json (objects are merged one level deep).

    Every figure written carries the host's speed (``bench.host_speed``, timed once per
    run): a figure object in its own ``host_speed`` entry, a figure that is a plain number
    under its name in the top-level ``host_speed`` object (``host_speed[name]``)."""
    from bench.host_speed import once

    data = load_results()
    for key, value in values.items():
        figure = not key.startswith("_") and key != "host_speed"
        if figure and isinstance(value, dict):
            value = {**value, "host_speed": once()}
        elif figure:
            data.setdefault("host_speed", {})[key] = once()
        if isinstance(value, dict) and isinstance(data.get(key), dict) and not key.startswith("_"):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    RESULTS.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    return data


def write_rows(key: str, rows: list[str], notes: list[str] | None = None) -> None:
    """Store ``rows`` (markdown table lines) under ``key`` and re-render the server section."""
    data = load_results()
    stored = data.get("_rows", {})
    stored[key] = rows
    note_store = data.get("_notes", {})
    if notes is not None:
        note_store[key] = notes
    update_results({"_rows": stored, "_notes": note_store})
    render_section()


def wrap(note: str, width: int = WIDTH) -> str:
    """``note`` with its lines wrapped at ``width``; table lines and blank lines kept."""
    out = []
    for line in note.split("\n"):
        if not line.strip() or line.lstrip().startswith("|"):
            out.append(line)
            continue
        indent = "  " if line.startswith("- ") else ""
        out.append(
            textwrap.fill(
                line,
                width,
                subsequent_indent=indent,
                break_long_words=False,
                break_on_hyphens=False,
            )
        )
    return "\n".join(out)


def render_section() -> None:
    """Rewrite the text between the server section's markers from the stored rows."""
    data = load_results()
    stored: dict[str, list[str]] = data.get("_rows", {})
    keys = [k for k in ORDER if k in stored] + sorted(k for k in stored if k not in ORDER)
    table = [k for k in keys if stored[k] and stored[k][0].startswith("| ")]
    blocks = [k for k in keys if stored[k] and k not in table]
    lines = [HEADER]
    for key in table:
        lines += stored[key]
    for key in blocks:
        lines += [wrap(row) for row in stored[key]]
    notes = data.get("_notes", {})
    for key in [*keys, *sorted(k for k in notes if k not in keys)]:
        for note in notes.get(key, []):
            lines.append("")
            lines.append(wrap(note))
    body = "\n".join(lines)
    text = BENCHMARKS.read_text()
    start, end = text.index(BEGIN) + len(BEGIN), text.index(END)
    BENCHMARKS.write_text(text[:start] + "\n" + body + "\n" + text[end:])

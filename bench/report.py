"""Where the server benchmarks put their figures: ``bench/results.json`` and BENCHMARKS.md.

``update_results`` merges keys into ``bench/results.json``. ``write_rows(key, rows)``
keeps a bench's table rows (under ``_rows`` in the same file) and re-renders the
``server`` section of BENCHMARKS.md from all stored rows, so each script can be rerun
alone and the section stays whole. Only the text between ``<!-- section:server -->``
and ``<!-- /section:server -->`` is ever rewritten.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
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
    "api_load_before",
    "api_load_prev",
    "api_load",
    "api_load_push",
    "clips",
    "fuzz",
]

HEADER = """## Study server

Figures of `bench/` on a loopback server (`dualguide serve` in a subprocess, SQLite in a
temporary data folder). Targets from DESIGN.md: a participant waits p95 <= 0.5 s beyond
the robot's own motion for the next clip; 50 concurrent scripted participants get 0
errors at p99 <= 100 ms; clips render + encode >= 1x real time; fuzzing finds no 5xx.
The machine is shared: other work ran on the same 2 cores during these runs.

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
    """Merge ``values`` into bench/results.json (objects are merged one level deep)."""
    data = load_results()
    for key, value in values.items():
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


def render_section() -> None:
    """Rewrite the text between the server section's markers from the stored rows."""
    data = load_results()
    stored: dict[str, list[str]] = data.get("_rows", {})
    keys = [k for k in ORDER if k in stored] + sorted(k for k in stored if k not in ORDER)
    lines = [HEADER]
    for key in keys:
        lines += stored[key]
    notes = data.get("_notes", {})
    for key in keys:
        for note in notes.get(key, []):
            lines.append("")
            lines.append(note)
    body = "\n".join(lines)
    text = BENCHMARKS.read_text()
    start, end = text.index(BEGIN) + len(BEGIN), text.index(END)
    BENCHMARKS.write_text(text[:start] + "\n" + body + "\n" + text[end:])

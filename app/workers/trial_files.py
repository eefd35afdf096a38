"""Checkpoint files of trial learners: atomic writes, setting an unloadable one aside."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


def set_aside(path: Path, exc: Exception) -> None:
    """Keep an unloadable checkpoint for inspection and start the trial over.

    Starting over is safe: the web teacher answers every already-answered query from the
    database at once (the seeded learner asks them again in the same order) and reuses
    the stored unanswered one, so the participant is asked nothing twice.
    """
    print(f"checkpoint {path} not loadable ({type(exc).__name__}: {exc}); replaying the trial")
    os.replace(path, path.with_name(path.name + ".unloadable"))


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write ``data`` to ``path`` atomically (a crash leaves the old file or the new one)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data))
    os.replace(tmp, path)


def resume_count(teacher: Any, count: int) -> None:
    """Tell a resumed trial's teacher how many queries the learner has asked already."""
    if hasattr(teacher, "asked"):
        teacher.asked = int(count)


def as_float(value: Any) -> float | None:
    """``value`` as a float (None stays None)."""
    return None if value is None else float(value)

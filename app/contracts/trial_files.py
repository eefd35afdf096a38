"""Checkpoint files of trial learners: atomic writes, setting an unloadable one aside, and a
trial folder packed as one archive (how a trial's files travel through the database)."""

from __future__ import annotations

import io
import json
import os
import tarfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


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


def resume(path: Path, load: Callable[[], T], teacher: Any, asked: Callable[[T], int]) -> T | None:
    """The learner saved at ``path`` (``load``), or None: no checkpoint, or one set aside.

    The resumed trial's teacher is told how many queries the learner has asked already
    (``asked``), so the next query it numbers is the unanswered one.
    """
    if not path.exists():
        return None
    try:
        learner = load()
    except Exception as exc:  # noqa: BLE001 (any unreadable checkpoint: replay instead)
        set_aside(path, exc)
        return None
    if hasattr(teacher, "asked"):
        teacher.asked = int(asked(learner))
    return learner


def as_float(value: Any) -> float | None:
    """``value`` as a float (None stays None)."""
    return None if value is None else float(value)


def pack_folder(folder: Path) -> bytes:
    """The files of ``folder`` as a gzipped tar (names relative to it)."""
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz") as tar:
        for path in sorted(folder.rglob("*")):
            if path.is_file() and not path.name.endswith(".tmp"):
                tar.add(path, arcname=str(path.relative_to(folder)))
    return buffer.getvalue()


def unpack_folder(data: bytes, folder: Path) -> None:
    """Write the files of a ``pack_folder`` archive into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        tar.extractall(folder, filter="data")

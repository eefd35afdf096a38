"""The robot arm's STOP latch: the experimenter's STOP on the study page, and its release.

One arm per server (``Settings.robot``). STOP writes ``<data_dir>/robot-stop``; the worker
that holds the arm watches for it (``app.workers.run_trial.watch_robot_stop``) and stops
the arm within one 200 ms step, its trial pauses, and the supervisor starts no trial on
the arm while the latch is set (participants see "waiting for the robot"). Resume
removes it; the paused trial then resumes from its checkpoint.

Who may STOP and release the arm (:func:`may_operate`): an admin
(``Experimenter.is_admin``) and the experimenters who can open a study of a real task
(its owner and collaborators, ``app.services.access``). For anyone else the routes answer
404, as for a route that does not exist. Each STOP and release is logged at INFO with the
experimenter who did it (:func:`log_operation`).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from app.models import Experimenter
from app.services.access import visible_studies
from sim.catalog import ALL_TASKS

log = logging.getLogger("dualguide.robot")


def stop_file(settings: Any) -> Path:
    """Where the latch lives (a file, so the trial workers see it without the database)."""
    return Path(settings.data_dir) / "robot-stop"


def request_stop(settings: Any) -> float:
    """Set the latch; returns when it was set (``time.time()``)."""
    at = time.time()
    path = stop_file(settings)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"{at}\n")
    return at


def clear_stop(settings: Any) -> None:
    """Release the latch: trials on the arm may start again."""
    stop_file(settings).unlink(missing_ok=True)


def is_stopped(settings: Any) -> bool:
    return stop_file(settings).exists()


def may_operate(db: Session, user: Experimenter) -> bool:
    """Whether ``user`` may STOP and release the arm: an admin, or an experimenter of a
    study on it (one arm per server: every study of a real task uses it)."""
    if user.is_admin:
        return True
    return any(
        (entry := ALL_TASKS.get(study.task)) is not None and entry.real
        for study in visible_studies(db, user)
    )


def log_operation(user: Experimenter, action: str, at: float) -> None:
    """Record who set or released the latch (the server log, at INFO)."""
    role = "admin" if user.is_admin else "experimenter"
    log.info("robot %s by %s %r (id %d) at %.3f", action, role, user.username, user.id, at)


def pool_problem(settings: Any, task: str) -> str | None:
    """Why a preference study of real ``task`` cannot run here (None: its pool is ready).

    Its pool is collected on the configured arm once (``dualguide robot-pool``,
    :mod:`learners.preference.robot_pool`), in the server's pool cache.
    """
    from learners.preference.robot_pool import robot_pool_ready
    from sim.real import CalibrationError, configured_calibration

    try:
        calibration = configured_calibration(settings.robot or None)
    except CalibrationError as exc:
        return str(exc)
    if calibration is None:
        return "no robot is configured (DUALGUIDE_ROBOT)"
    return robot_pool_ready(task, calibration.name, settings.cache)

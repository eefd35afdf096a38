"""Settings of the study server, read from ``DUALGUIDE_*`` environment variables or ``.env``.

Every configurable value lives here (FastAPI full-stack template, ``core/config.py``):
the database URL, the data folder for clips and checkpoints, the session secret and the
cap on learners running at once.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path
from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Study-server settings.

    data_dir: folder holding the SQLite database (by default), clips and checkpoints.
    database_url: any SQLAlchemy URL; default ``sqlite:///<data_dir>/dualguide.db`` (WAL).
    secret_key: signs session cookies; default generated on first start and kept in
        ``<data_dir>/secret_key`` so sessions survive restarts.
    max_concurrent_learners: how many trial learners (worker processes) run at once;
        further trials wait in a queue and the participant is told so.
    learner_factory: ``module:function`` or ``path/file.py:function`` that builds trial
        learners instead of the real ones (a test hook; empty in production).
    clip_max_frames: a query clip shows at most this many of the most recent steps.
    answer_poll_s: how often a waiting worker polls the database for the answer.
    demo_budget: training steps per trial of the demo study (``serve --demo``).
    demo_participants: participants of the demo study.
    worker_max_restarts: a trial whose worker crashed this many times is marked failed.
    eval_episodes: episodes of the final policy evaluation after an evaluative trial.
    preference_pool_size: trajectories pooled for preference trials (0: Table 5's 120).
    idle_pause_s: a worker waiting this long on a participant whose page is closed is
        stopped (its slot freed); the trial resumes when the participant comes back.
    look_ahead: preference look-ahead (``app.workers.look_ahead``): "1" on (the other
        answer's branch only with a spare core), "both" (both answers always), "0" off.
    render_ahead: draw clip frames in the participant's idle time (``app.workers.render_ahead``).
    timing_log: a file to log each request's time and event-loop lags to ("" = off).
    cache: where preference trials cache their trajectory pools (None: the learners'
        default, ``~/.cache/dualguide``).
    robot: the calibration file of the robot arm (``sim.real.Calibration``); only when it
        is set are Reaching-Real / Placing-Real offered to new studies ("" = no arm).
    worker_nice: how much nicer (lower CPU priority) than the server its trial workers and
        their fork server run, so a trial's training never starves the participants' pages
        (Linux shares a session's CPU by niceness; 0 = the server's own priority).
    """

    model_config = SettingsConfigDict(env_prefix="DUALGUIDE_", env_file=".env", extra="ignore")

    data_dir: Path = Path("data")
    database_url: str = ""
    secret_key: str = ""
    max_concurrent_learners: int = Field(default=2, ge=1)
    learner_factory: str = ""
    clip_max_frames: int = Field(default=25, ge=1)
    answer_poll_s: float = Field(default=0.1, gt=0)
    demo_budget: int = Field(default=60, ge=1)
    demo_participants: int = Field(default=6, ge=1)
    worker_max_restarts: int = Field(default=3, ge=0)
    eval_episodes: int = Field(default=2, ge=0)
    preference_pool_size: int = Field(default=0, ge=0)
    idle_pause_s: float = Field(default=900.0, gt=0)
    worker_nice: int = Field(default=5, ge=0, le=19)
    look_ahead: Literal["0", "1", "both"] = "1"
    render_ahead: bool = True
    timing_log: str = ""
    cache: Path | None = None
    robot: str = ""

    def resolved(self) -> Settings:
        """Fill in the defaults that depend on the data folder (creating it)."""
        data_dir = self.data_dir.expanduser().resolve()
        data_dir.mkdir(parents=True, exist_ok=True)
        url = self.database_url or f"sqlite:///{data_dir / 'dualguide.db'}"
        key = self.secret_key or _kept_secret(data_dir / "secret_key")
        return self.model_copy(
            update={"data_dir": data_dir, "database_url": url, "secret_key": key}
        )

    @property
    def clips_dir(self) -> Path:
        """Where rendered query clips are written."""
        return self.data_dir / "clips"

    @property
    def checkpoints_dir(self) -> Path:
        """Where learner checkpoints are written."""
        return self.data_dir / "checkpoints"


def _kept_secret(path: Path) -> str:
    """Read the secret kept in ``path``, generating it (mode 0600) on first start."""
    if path.exists():
        return path.read_text().strip()
    key = secrets.token_urlsafe(48)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write(key)
    return key


def load_settings(**overrides: object) -> Settings:
    """Settings from the environment, with explicit overrides (command-line options) on top."""
    given = {k: v for k, v in overrides.items() if v is not None}
    return Settings(**given).resolved()

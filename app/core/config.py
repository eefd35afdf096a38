"""Settings of the study server, read from ``DUALGUIDE_*`` environment variables or ``.env``.

Every configurable value lives here (FastAPI full-stack template, ``core/config.py``):
the database URL, the data folder for clips and checkpoints, the session secret, the
cap on learners running at once, and the security settings of a server on the internet
(public URL, cookie flags, trusted proxies, login limits, body caps; DESIGN.md "Security").
"""

from __future__ import annotations

import os
import re
import secrets
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator, model_validator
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
    answer_poll_s: how often a waiting worker polls the database for the answer (its mean
        half is part of every key -> next clip wait; one indexed read per poll). On SQLite
        the worker also reads it as soon as anything is committed (``CommitWatch``, a
        pragma every 10 ms), so there the answer is picked up in about 5 ms.
    demo_budget: training steps per trial of the demo study (``serve --demo``).
    demo_participants: participants of the demo study.
    worker_max_restarts: a trial whose worker crashed this many times is marked failed.
    eval_episodes: episodes of the final policy evaluation after an evaluative trial.
    preference_pool_size: trajectories pooled for preference trials (0: Table 5's 120).
    idle_pause_s: a worker waiting this long on a participant whose page is closed is
        stopped (its slot freed); the trial resumes when the participant comes back.
    recruit_hold_s: a slot the public study link handed out and its participant has not
        started (pressed Start) this long is given back to the link, under a new link token
        (``app.services.recruit.release_unstarted``).
    query_idle_s: a query its participant leaves unanswered this long, the page open or
        not, stops the trial's worker (its slot freed; the trial "idle"); the page says so
        and the participant's key resumes it on the same query, from its checkpoint.
    worker_stall_s: a worker that shows no progress this long while it does not wait on an
        answer (no step, no query, no answer taken) is killed and its trial restarted from
        its checkpoint (as after a crash; a done trial's final evaluation is not watched).
    look_ahead: the next query prepared for each answer while the person watches
        (preference: ``app.workers.look_ahead``; evaluative: ``app.workers.branch_ahead``):
        "1" on (without a spare core: the evaluative less likely answers' branches not
        computed, the preference other answer's clips not drawn), "both" (every answer
        always), "0" off.
    render_ahead: draw clip frames in the participant's idle time (``app.workers.render_ahead``).
    clip_cache: keep encoded preference clips by content in ``<cache>/clips`` for every
        trial on the machine (``app.workers.clip_cache``; ``DUALGUIDE_CLIP_CACHE=0``: off).
    prepare_clips: draw the candidate clips of every preference study's task into that
        cache in the background (niceness 19, once per machine; ``app.workers.prepare_clips``).
    prepare_clips_ahead: with ``prepare_clips`` and ``clip_cache``, also draw the clips of
        every other simulated task while no trial runs (niceness 19, stopped when one is
        queued; the tasks of the server's studies first), so that a preference study made
        later finds its clips ready.
    prepare_first_queries: make the first query of each participant's first trial in the
        background while no trial runs (niceness 19; ``app.workers.first_query``), so their
        Start shows it at once, also right after the server starts.
    timing_log: a file to log each request's time and event-loop lags to ("" = off).
    cache: where preference trials cache their trajectory pools (None: the learners'
        default, ``~/.cache/dualguide``).
    prestart: start a trial's robot before its participant reaches it (while they read the
        instructions or the previous trial's result), so its first query is ready when they
        arrive (``app.services.flow.prestart``); the trial's time T still starts on arrival.
    prestart_early: also start the next trial's robot as soon as the participant arrives at
        the current one, so it waits at its first query even for a "Continue" clicked at
        once (its learner is built while the current trial runs, sharing the CPU then):
        "1" on arrival, "0" never, "auto" (default) once the current trial has its first
        query, while the trials running and queued leave a core for it, its worker nicer
        until the participant arrives (``Supervisor._prestart_early``).
    robot: the calibration file of the robot arm (``sim.real.Calibration``); only when it
        is set are Reaching-Real / Placing-Real offered to new studies ("" = no arm).
    worker_nice: how much nicer (lower CPU priority) than the server its trial workers and
        their fork server run, so a trial's training never starves the participants' pages
        (Linux shares a session's CPU by niceness; 0 = the server's own priority).
    executor: where trial learners run: "local" (worker processes of this server, at most
        ``max_concurrent_learners``) or "ray" (one Ray actor per trial, on any node with a
        free CPU; as many at once as the cluster has free CPUs).
    ray_address: the Ray cluster to join with ``executor=ray`` (``auto``, ``HOST:PORT``);
        empty: a local Ray started by the server.
    answer_recheck_s: under Ray, answers arrive by call; the database is still read this
        often by a waiting trial, as a safety net.
    public_url: the address participants and experimenters reach the server at (e.g.
        ``https://study.lab.example``); every shown or printed participant link starts with
        it, and state-changing experimenter requests must come from its origin. Empty: the
        address ``serve`` listens on (``http://127.0.0.1:8000``), never the request's Host.
    cookie_secure: send the session cookie with the Secure flag (HTTPS only); default: on
        when ``public_url`` is https.
    session_max_age_s: an experimenter session expires this long after its login.
    trusted_proxies: comma-separated addresses of reverse proxies whose
        ``X-Forwarded-For`` / ``X-Forwarded-Proto`` are believed (none by default: the
        client address is the TCP peer's).
    login_max_per_address / login_max_per_username: login attempts allowed per client
        address / per username from one client address within ``login_window_s``; more
        get 429 with Retry-After (a username is counted per address, so guesses from one
        address never lock it out from another).
    login_window_s: the window, in seconds, in which those login attempts are counted.
    login_hash_concurrency: argon2 checks running at once (each costs about 64 MiB).
    participant_body_max: byte cap of a participant's request body (413 over it).
    admin_body_max: byte cap of an experimenter's request body (study texts included).
    head_max_bytes / head_max_count: caps of a request's head (request line and headers:
        their total bytes / the number of headers); over either, 431.
    frame_ancestors: CSP ``frame-ancestors`` sources allowed to frame participant pages
        (e.g. ``https://survey.example``); empty: no framing anywhere.
    """

    model_config = SettingsConfigDict(env_prefix="DUALGUIDE_", env_file=".env", extra="ignore")

    data_dir: Path = Path("data")
    database_url: str = ""
    secret_key: str = ""
    max_concurrent_learners: int = Field(default=2, ge=1)
    learner_factory: str = ""
    clip_max_frames: int = Field(default=25, ge=1)
    answer_poll_s: float = Field(default=0.05, gt=0)
    demo_budget: int = Field(default=60, ge=1)
    demo_participants: int = Field(default=6, ge=1)
    worker_max_restarts: int = Field(default=3, ge=0)
    eval_episodes: int = Field(default=2, ge=0)
    preference_pool_size: int = Field(default=0, ge=0)
    idle_pause_s: float = Field(default=900.0, gt=0)
    recruit_hold_s: float = Field(default=1800.0, gt=0)
    query_idle_s: float = Field(default=90.0, gt=0)
    worker_stall_s: float = Field(default=300.0, gt=0)
    worker_nice: int = Field(default=5, ge=0, le=19)
    executor: Literal["local", "ray"] = "local"
    ray_address: str = ""
    answer_recheck_s: float = Field(default=2.0, gt=0)
    public_url: str = ""
    cookie_secure: bool | None = None
    session_max_age_s: float = Field(default=12 * 3600.0, gt=0)
    trusted_proxies: str = ""
    login_max_per_address: int = Field(default=20, ge=1)
    login_max_per_username: int = Field(default=20, ge=1)
    login_window_s: float = Field(default=60.0, gt=0)
    login_hash_concurrency: int = Field(default=2, ge=1)
    participant_body_max: int = Field(default=24 * 1024, ge=1024)
    admin_body_max: int = Field(default=256 * 1024, ge=4096)
    head_max_bytes: int = Field(default=16 * 1024, ge=4096)
    head_max_count: int = Field(default=100, ge=16)
    frame_ancestors: str = ""

    @field_validator("public_url")
    @classmethod
    def _plain_base(cls, url: str) -> str:
        url = url.strip().rstrip("/")
        if url and not re.fullmatch(r"https?://[^/?#\s]+(/[^?#\s]*)?", url):
            raise ValueError(
                f"public_url must look like https://host[:port][/path], not {url[:100]!r}"
            )
        return url

    @field_validator("prestart_early", mode="before")
    @classmethod
    def _early_flag(cls, value: object) -> object:
        # a plain on/off (True / False, "true" / "false") still reads as before
        if isinstance(value, bool):
            return "1" if value else "0"
        if isinstance(value, str) and value.lower() in ("true", "false", "on", "off"):
            return "1" if value.lower() in ("true", "on") else "0"
        return value

    @model_validator(mode="after")
    def _ray_needs_shared_database(self) -> Settings:
        # Ray actors on other nodes cannot open this machine's SQLite file (and SQLite on a
        # network file system loses writes): a cluster needs a database every node reaches.
        # A local Ray (no address) runs its actors here, where SQLite works.
        sqlite = not self.database_url or self.database_url.startswith("sqlite")
        if self.executor == "ray" and self.ray_address and sqlite:
            raise ValueError(
                f"executor=ray on the Ray cluster at {self.ray_address!r} needs a database "
                "every node can reach: set DUALGUIDE_DATABASE_URL=postgresql+psycopg://... "
                "(SQLite works only with a local Ray: leave DUALGUIDE_RAY_ADDRESS empty)"
            )
        return self

    look_ahead: Literal["0", "1", "both"] = "1"
    render_ahead: bool = True
    clip_cache: bool = True
    prepare_clips: bool = True
    prepare_clips_ahead: bool = True
    prepare_first_queries: bool = True
    prestart: bool = True
    prestart_early: Literal["0", "1", "auto"] = "auto"
    timing_log: str = ""
    cache: Path | None = None
    robot: str = ""

    def resolved(self) -> Settings:
        """Fill in the defaults that depend on the data folder (creating it)."""
        data_dir = self.data_dir.expanduser().resolve()
        data_dir.mkdir(parents=True, exist_ok=True)
        _make_private(data_dir)
        url = self.database_url or f"sqlite:///{data_dir / 'dualguide.db'}"
        key = self.secret_key or _kept_secret(data_dir / "secret_key")
        return self.model_copy(
            update={"data_dir": data_dir, "database_url": url, "secret_key": key}
        )

    def link_base(self) -> str:
        """The base of every shown or printed link: ``public_url``, else the default address."""
        return self.public_url or DEFAULT_BASE_URL

    @property
    def secure_cookies(self) -> bool:
        """Whether the session cookies carry the Secure flag."""
        if self.cookie_secure is not None:
            return self.cookie_secure
        return self.public_url.startswith("https://")

    @property
    def proxies(self) -> list[str]:
        """The trusted proxy addresses (empty: X-Forwarded-* headers are ignored)."""
        return [a.strip() for a in self.trusted_proxies.split(",") if a.strip()]

    @property
    def clips_dir(self) -> Path:
        """Where rendered query clips are written."""
        return self.data_dir / "clips"

    @property
    def checkpoints_dir(self) -> Path:
        """Where learner checkpoints are written."""
        return self.data_dir / "checkpoints"


#: Where ``serve`` listens by default; links use it when no ``public_url`` is configured.
DEFAULT_BASE_URL = "http://127.0.0.1:8000"


def _make_private(data_dir: Path) -> None:
    """Data folder 0700 (it holds the database, the secret and participants' clips)."""
    try:
        if data_dir.stat().st_mode & 0o077:
            data_dir.chmod(0o700)
    except PermissionError:  # a folder owned by someone else: leave it as its owner set it
        pass


def private_file(path: Path) -> None:
    """Create ``path`` empty with mode 0600 unless it exists, and make an existing one 0600."""
    try:
        os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    except FileExistsError:
        if path.stat().st_mode & 0o077:
            path.chmod(0o600)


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

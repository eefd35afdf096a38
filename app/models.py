"""Database entities of a study: who takes part, in which order, what was asked and answered.

Experimenter -> Study -> Condition (the learning algorithms compared) and Participant
(a link token and a counterbalanced order) -> Trial (one condition run for one
participant) -> Query (what the robot asked, with its clip) -> Response (the answer).
SurveyAnswer holds the post-completion survey. ExperimenterSession rows are the logins
(the cookie carries only their random id); a study is seen by its owner and the
experimenters added as its collaborators (StudyCollaborator). Schema changes go through Alembic
(``migrations/``), never ``create_all``.
"""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship
from sqlalchemy.sql.expression import false

from app.status import Phase, TrialStatus


def utcnow() -> datetime:
    """The current time in UTC."""
    return datetime.now(UTC)


def as_utc(moment: datetime | None) -> datetime | None:
    """``moment`` as an aware UTC datetime (SQLite hands back naive values)."""
    if moment is None:
        return None
    return moment if moment.tzinfo else moment.replace(tzinfo=UTC)


class Base(DeclarativeBase):
    """Declarative base of all study-server tables."""


class Experimenter(Base):
    """A person who configures studies and reads their results."""

    __tablename__ = "experimenter"
    id: Mapped[int] = mapped_column(primary_key=True)
    username: Mapped[str] = mapped_column(String(80), unique=True)
    password_hash: Mapped[str] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    #: an admin (``dualguide admin create --admin``) may also STOP and release the robot
    #: arm, which otherwise only the experimenters of a study on it may (``app.services.robot``)
    is_admin: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())


class Study(Base):
    """A human study: one task, one guidance type, the conditions every participant trains.

    Names are unique per owner (two experimenters may both have a "pilot"); slugs, being
    public links, are unique across the server.
    """

    __tablename__ = "study"
    __table_args__ = (UniqueConstraint("owner_id", "name", name="uq_study_owner_name"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    task: Mapped[str] = mapped_column(String(40))
    guidance: Mapped[str] = mapped_column(String(20))  # a name of app.guidance.TYPES
    instructions: Mapped[str] = mapped_column(Text)
    seed: Mapped[int] = mapped_column(Integer, default=0)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    # the experimenter who created it (``study create --file``: the first admin, or the
    # one named); None (studies made before owners existed, or by tools): every
    # experimenter sees it
    owner_id: Mapped[int | None] = mapped_column(ForeignKey("experimenter.id"))
    #: the public study link ``/s/<slug>`` (online recruitment, ``app.services.recruit``)
    slug: Mapped[str | None] = mapped_column(String(80), unique=True)
    #: the query-string name of the recruiter's participant id (PROLIFIC_PID, workerId, ...)
    external_id_param: Mapped[str | None] = mapped_column(String(40))
    #: shown on the thanks page; or the address the thanks page sends the participant to
    completion_code: Mapped[str | None] = mapped_column(String(80))
    completion_url: Mapped[str | None] = mapped_column(String(500))
    #: at most this many participants through the public link (None: the study's slots)
    recruit_cap: Mapped[int | None] = mapped_column(Integer)
    #: share of a trial's queries that are known-answer catch queries (None / 0: none)
    catch_rate: Mapped[float | None] = mapped_column(Float)
    #: the recruiter's ids are trusted: a returning id reaches its slot from any browser
    #: (default: only from the browser that started it, ``app.services.recruit``)
    trust_external_ids: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())
    conditions: Mapped[list[Condition]] = relationship(
        back_populates="study", order_by="Condition.index", cascade="all, delete-orphan"
    )
    participants: Mapped[list[Participant]] = relationship(
        back_populates="study", order_by="Participant.number", cascade="all, delete-orphan"
    )


class Condition(Base):
    """One algorithm of a study (e.g. DREF) with its budget (steps or queries) and parameters."""

    __tablename__ = "condition"
    __table_args__ = (UniqueConstraint("study_id", "index"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("study.id"))
    index: Mapped[int] = mapped_column(Integer)
    label: Mapped[str] = mapped_column(String(40))
    algo: Mapped[str] = mapped_column(String(40))
    budget: Mapped[int] = mapped_column(Integer)
    #: the condition's complete parameters by catalog name ({"k": 3, "c": 0.5}), resolved
    #: once when the study is made (``app.services.studies.StudySpec``)
    params: Mapped[dict | None] = mapped_column(JSON)
    study: Mapped[Study] = relationship(back_populates="conditions")


class Participant(Base):
    """A person taking part through an unguessable link; ``order`` is fixed at creation.

    phase: a :class:`app.status.Phase` (instructions, trial, survey, done, withdrawn).
    order: condition indexes in the order this participant trains them.
    """

    __tablename__ = "participant"
    __table_args__ = (
        UniqueConstraint("study_id", "number"),
        UniqueConstraint("study_id", "external_id", name="uq_participant_external"),
    )
    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("study.id"))
    number: Mapped[int] = mapped_column(Integer)
    #: the recruiter's id of the person (``Study.external_id_param``), if they came by /s/
    external_id: Mapped[str | None] = mapped_column(String(200))
    #: when the public study link handed this slot out (None: not through it)
    recruited_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    #: SHA-256 of the browser cookie of the public-link visit that got this slot
    recruit_browser: Mapped[str | None] = mapped_column(String(64))
    #: when the participant link was first opened (a slot opened by its direct link is
    #: never handed out by the public link)
    opened_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    token: Mapped[str] = mapped_column(String(64), unique=True, index=True)
    order: Mapped[list[int]] = mapped_column(JSON)
    phase: Mapped[str] = mapped_column(String(20), default=Phase.INSTRUCTIONS)
    current_position: Mapped[int] = mapped_column(Integer, default=0)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    study: Mapped[Study] = relationship(back_populates="participants")
    trials: Mapped[list[Trial]] = relationship(
        back_populates="participant", order_by="Trial.position", cascade="all, delete-orphan"
    )


class Trial(Base):
    """One condition trained by one participant, run by a background worker process.

    status: a :class:`app.status.TrialStatus`: pending (not reached), queued (waiting for a
    worker slot), running, paused (its participant went away; resumes on their return),
    done, failed, cancelled.
    worker_token: the lease of the worker process allowed to run it; a worker whose
    token no longer matches stops (a restarted server hands out new leases).
    seen_at: when a web process that does not supervise (several share one database)
    last saw the trial's participant; the supervising one reads it before pausing.
    worker_node: where its worker runs (host name, or the Ray node), for the dashboard.
    """

    __tablename__ = "trial"
    __table_args__ = (UniqueConstraint("participant_id", "position"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participant.id"))
    condition_id: Mapped[int] = mapped_column(ForeignKey("condition.id"))
    position: Mapped[int] = mapped_column(Integer)
    status: Mapped[str] = mapped_column(String(20), default=TrialStatus.PENDING)
    steps_done: Mapped[int] = mapped_column(Integer, default=0)
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    seen_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    worker_node: Mapped[str | None] = mapped_column(String(100))
    worker_pid: Mapped[int | None] = mapped_column(Integer)
    worker_token: Mapped[str | None] = mapped_column(String(64))
    restarts: Mapped[int] = mapped_column(Integer, default=0)
    final_return: Mapped[float | None] = mapped_column(Float)
    final_success: Mapped[float | None] = mapped_column(Float)
    theta: Mapped[list[float] | None] = mapped_column(JSON)
    feature_names: Mapped[list[str] | None] = mapped_column(JSON)
    latest_clip: Mapped[str | None] = mapped_column(String(300))
    error: Mapped[str | None] = mapped_column(Text)
    #: provenance: the code that ran it (``app.core.version``), its learner's seed and the
    #: SHA-256 of its final checkpoint
    code_version: Mapped[str | None] = mapped_column(String(80))
    learner_seed: Mapped[int | None] = mapped_column(Integer)
    checkpoint_sha256: Mapped[str | None] = mapped_column(String(64))
    #: a done trial whose final policy evaluation is still to be stored (it runs after the
    #: trial is done; ``app.workers.run_trial.evaluate_after_done``)
    evaluation_pending: Mapped[bool | None] = mapped_column(Boolean)
    participant: Mapped[Participant] = relationship(back_populates="trials")
    condition: Mapped[Condition] = relationship()
    queries: Mapped[list[Query]] = relationship(
        back_populates="trial", order_by="Query.seq", cascade="all, delete-orphan"
    )


class Query(Base):
    """What the robot asked (seq-th question of its trial), with the clip(s) to show.

    kind: the guidance type of the query (``app.guidance``): evaluative (one clip, U/T/Y)
    or preference (clips a and b, 1/2).
    clip_path / clip_path_b: relative to the data folder's ``clips`` directory.
    """

    __tablename__ = "query"
    __table_args__ = (UniqueConstraint("trial_id", "seq"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trial.id"), index=True)
    seq: Mapped[int] = mapped_column(Integer)
    kind: Mapped[str] = mapped_column(String(20))
    step: Mapped[int] = mapped_column(Integer, default=0)
    abstract_state: Mapped[list[int] | None] = mapped_column(JSON)
    info: Mapped[dict | None] = mapped_column(JSON)
    clip_path: Mapped[str | None] = mapped_column(String(300))
    clip_path_b: Mapped[str | None] = mapped_column(String(300))
    clip_sha256: Mapped[str | None] = mapped_column(String(64))
    clip_sha256_b: Mapped[str | None] = mapped_column(String(64))
    #: a known-answer query (``app.guidance``: catch queries); never reaches the learner
    catch: Mapped[bool | None] = mapped_column(Boolean, default=False)
    #: the answer a catch query expects
    expected_answer: Mapped[int | None] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    shown_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    trial: Mapped[Trial] = relationship(back_populates="queries")
    response: Mapped[Response | None] = relationship(back_populates="query", uselist=False)

    @staticmethod
    def clip_columns(paths: list[str], hashes: list[str]) -> dict[str, str | None]:
        """The clip columns of a query showing ``paths`` (one or two) with their SHA-256s."""
        return {
            "clip_path": paths[0],
            "clip_path_b": paths[1] if len(paths) > 1 else None,
            "clip_sha256": hashes[0] if hashes else None,
            "clip_sha256_b": hashes[1] if len(hashes) > 1 else None,
        }


class Response(Base):
    """The participant's committed answer to a query (at most one per query).

    answer: +1 / -1 / 0 for evaluative (U / T / Y); 0 / 1 for preference (keys 1 / 2).
    """

    __tablename__ = "response"
    id: Mapped[int] = mapped_column(primary_key=True)
    query_id: Mapped[int] = mapped_column(ForeignKey("query.id"), unique=True)
    answer: Mapped[int] = mapped_column(Integer)
    key: Mapped[str] = mapped_column(String(4))
    answered_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    query: Mapped[Query] = relationship(back_populates="response")


class SurveyAnswer(Base):
    """One answer of the post-completion survey: a 1-5 rating per trial, or the comment.

    question: "E" (overall experience), "I" (intelligence / reward match), "C" (ease)
    with ``trial_id`` and ``value``; or "comment" with ``text`` and no trial.
    """

    __tablename__ = "survey_answer"
    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participant.id"), index=True)
    trial_id: Mapped[int | None] = mapped_column(ForeignKey("trial.id"))
    question: Mapped[str] = mapped_column(String(20))
    value: Mapped[int | None] = mapped_column(Integer)
    text: Mapped[str | None] = mapped_column(Text)
    answered_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    trial: Mapped[Trial | None] = relationship()


class StoredClip(Base):
    """A query clip kept in the database, for workers on other machines (Ray executor).

    path: the clip's path relative to the clips folder (``Query.clip_path``), under which
    the web server serves it when no file of that name is in its own folder.
    """

    __tablename__ = "stored_clip"
    path: Mapped[str] = mapped_column(String(300), primary_key=True)
    data: Mapped[bytes] = mapped_column(LargeBinary)


class StoredCheckpoint(Base):
    """A trial's latest checkpoint folder (a gzipped tar), for resuming on another machine."""

    __tablename__ = "stored_checkpoint"
    trial_id: Mapped[int] = mapped_column(ForeignKey("trial.id"), primary_key=True)
    data: Mapped[bytes] = mapped_column(LargeBinary)
    saved_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class ExperimenterSession(Base):
    """A login: the cookie holds a random secret, ``id`` is its SHA-256 (a copy of the
    database logs nobody in); logout or a new password deletes the row.

    expires_at: after it the row no longer logs anyone in (``session_max_age_s``).
    """

    __tablename__ = "experimenter_session"
    id: Mapped[str] = mapped_column(String(64), primary_key=True)
    experimenter_id: Mapped[int] = mapped_column(
        ForeignKey("experimenter.id", ondelete="CASCADE"), index=True
    )
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    experimenter: Mapped[Experimenter] = relationship()


class StudyCollaborator(Base):
    """An experimenter the study's owner let in (sees and runs the study like the owner)."""

    __tablename__ = "study_collaborator"
    __table_args__ = (UniqueConstraint("study_id", "experimenter_id"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("study.id", ondelete="CASCADE"), index=True)
    experimenter_id: Mapped[int] = mapped_column(ForeignKey("experimenter.id", ondelete="CASCADE"))
    added_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    experimenter: Mapped[Experimenter] = relationship()

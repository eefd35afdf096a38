"""Creating experimenters, studies and counterbalanced participants."""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app import guidance
from app.core.errors import Conflict, Invalid, NotFound
from app.core.security import dummy_hash, hash_password, new_token, verify_password
from app.core.sessions import revoke_all
from app.core.text import Text, check_text
from app.models import Condition, Experimenter, Participant, Study, Trial
from app.services.counterbalance import order_for
from learners import catalog


def create_experimenter(
    db: Session, username: str, password: str, admin: bool | None = None
) -> Experimenter:
    """Add an experimenter (or reset the password of an existing one).

    admin: make them an admin (True) or not (False); None keeps an existing one's role
    (a new one is not an admin).
    """
    username = username.strip()
    try:
        check_text(username)
    except ValueError as exc:
        raise Invalid(f"username: {exc}") from None
    if not username or len(password) < 8:
        raise Invalid("a username and a password of at least 8 characters are needed")
    user = db.scalar(select(Experimenter).where(Experimenter.username == username))
    if user is None:
        user = Experimenter(username=username, password_hash=hash_password(password))
        db.add(user)
    else:
        user.password_hash = hash_password(password)
        revoke_all(db, user.id)  # a new password logs every old login out at once
    if admin is not None:
        user.is_admin = admin
    db.flush()
    return user


def authenticate(db: Session, username: str, password: str) -> Experimenter | None:
    """The experimenter with these credentials, or None.

    An unknown username is checked against a dummy hash, so it costs the same argon2 time
    as a wrong password (the answer's timing does not tell which usernames exist).
    """
    user = db.scalar(select(Experimenter).where(Experimenter.username == username.strip()))
    if user is None:
        verify_password(dummy_hash(), password)
        return None
    if not verify_password(user.password_hash, password):
        return None
    return user


MIN_CONDITIONS, MAX_CONDITIONS = 2, 6
#: The longest instructions text (characters) a study may have.
INSTRUCTIONS_MAX = 20_000


def _stripped(value: object) -> object:
    return value.strip() if isinstance(value, str) else value


class ConditionSpec(BaseModel):
    """One condition of a new study: its label, algorithm, budget and own parameters.

    params: by their catalog names (``learners.catalog``), e.g. ``{"k": 3, "c": 0.5}`` for
    DREF; what is not given gets the Table 4 / 5 value of the study's task.
    """

    model_config = ConfigDict(extra="forbid")  # a misspelt key is an error, not a default

    label: Text = Field(min_length=1, max_length=40)
    _strip_label = field_validator("label", mode="before")(_stripped)
    algo: Text = Field(max_length=40)
    budget: int = Field(ge=1, le=1_000_000)
    params: dict[str, Any] = Field(default_factory=dict, max_length=16)


class StudySpec(BaseModel):
    """A study to create; missing parts get the defaults (the appendix's three conditions).

    One condition is accepted here, for tools that time one learner (``bench/``); what
    experimenters give (the form, the API, study files) is a :class:`StudyRequest`.
    An unknown key is refused (a misspelt ``n_participant`` would otherwise be a default).
    """

    model_config = ConfigDict(extra="forbid")

    name: Text = Field(min_length=1, max_length=200)
    task: Text = Field(default=catalog.REACHING_SIM.name, max_length=40)
    guidance: Text = Field(default=catalog.EVALUATIVE, max_length=20)
    conditions: list[ConditionSpec] | None = Field(
        default=None, min_length=1, max_length=MAX_CONDITIONS
    )
    budget: int | None = Field(default=None, ge=1, le=1_000_000)
    instructions: Text | None = Field(default=None, max_length=INSTRUCTIONS_MAX)
    n_participants: int = Field(default=6, ge=0, le=500)
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    #: online recruitment (``app.services.recruit``): the public link ``/s/<slug>``
    #: (default: from the name), the recruiter's id name, the cap, the thanks page's code
    #: or the address it sends the participant on to
    slug: str | None = Field(default=None, pattern=r"^[a-z0-9][a-z0-9-]{0,79}$")
    external_id_param: str = Field(default="PROLIFIC_PID", pattern=r"^[A-Za-z_][A-Za-z0-9_]{0,39}$")
    recruit_cap: int | None = Field(default=None, ge=0, le=100_000)
    completion_code: Text | None = Field(default=None, max_length=80)
    completion_url: Text | None = Field(default=None, max_length=500, pattern=r"^https?://\S+$")
    #: a returning recruiter id reaches its slot from any browser (default: only from the
    #: browser that got it; ``app.services.recruit``)
    trust_external_ids: bool = False
    #: share of each trial's queries that are known-answer catch queries (0: none)
    catch_rate: float = Field(default=0.0, ge=0.0, le=0.5)

    # a name of spaces is no name (the form strips it; the JSON API does the same)
    _strip_name = field_validator("name", mode="before")(_stripped)

    @field_validator("task")
    @classmethod
    def _known_task(cls, task: str) -> str:
        return catalog.task(task).name  # (UnknownTask, a ValueError, names the tasks)

    @field_validator("guidance")
    @classmethod
    def _known_guidance(cls, name: str) -> str:
        if name not in guidance.TYPES:
            raise ValueError(f"guidance must be one of {', '.join(guidance.TYPES)}")
        return name

    @model_validator(mode="after")
    def _fill_defaults(self) -> StudySpec:
        kind = guidance.get(self.guidance)
        budget = self.budget or kind.default_budget(self.task)
        if not self.conditions:
            self.conditions = [
                ConditionSpec(label=p.label, algo=p.algo, budget=budget) for p in kind.conditions
            ]
        for cond in self.conditions:
            try:
                kind.check_algo(cond.algo)
                cond.params = kind.params(self.task, cond.algo, cond.params)
            except ValueError as exc:
                raise ValueError(f"condition {cond.label!r}: {exc}") from None
        labels = [c.label for c in self.conditions]
        if len(set(labels)) != len(labels):
            raise ValueError("condition labels must differ")
        if not (self.instructions or "").strip():
            self.instructions = kind.instructions(self.task)
        return self


class StudyRequest(StudySpec):
    """What an experimenter fills in to create a study: 2 to 6 conditions to compare.

    The schema of the API (``POST /admin/api/studies``) and of study files
    (``dualguide study create --file``); ``study_document`` writes a stored study back in it.
    """

    conditions: list[ConditionSpec] | None = Field(
        default=None, min_length=MIN_CONDITIONS, max_length=MAX_CONDITIONS
    )
    #: the code version a ``study.json`` export was written by (provenance, not stored)
    code_version: Text | None = Field(default=None, max_length=100)


def create_study(
    db: Session,
    spec: StudySpec,
    owner: Experimenter | None = None,
    robot_configured: bool = False,
    robot_pool: Callable[[str], str | None] | None = None,
) -> Study:
    """Store a study with its conditions and ``spec.n_participants`` participants.

    ``owner``: the experimenter it belongs to (others see it only as collaborators); None
    for a study every experimenter sees (tools and tests; ``study create`` gives the first
    admin). Its name must differ from the owner's other studies' (Conflict). A real task
    (Reaching-Real, Placing-Real) is refused unless ``robot_configured`` (the server's
    ``robot`` setting names the arm's calibration file); a preference study of one also
    needs the pool collected on that arm: ``robot_pool(task)`` says why it cannot run
    (None: the pool is ready; ``app.services.robot.pool_problem``).
    """
    entry = catalog.task(spec.task)
    if entry.real and not robot_configured:
        raise Invalid(
            f"{entry.title} runs on a robot arm and none is configured: "
            "set DUALGUIDE_ROBOT to the arm's calibration file (README, 'A real arm')"
        )
    if entry.real and not guidance.get(spec.guidance).acts_in_task:
        problem = robot_pool(spec.task) if robot_pool is not None else "no pool check given"
        if problem is not None:
            raise Invalid(
                f"a preference study on {entry.title} shows clips of trajectories collected "
                f"on the robot beforehand, and there are none yet: {problem}"
            )
    if entry.real and guidance.get(spec.guidance).acts_in_task and (spec.catch_rate or 0) > 0:
        raise Invalid(
            f"catch queries are not offered on {entry.title}: a known-answer clip is a rollout "
            "of the task's scripted controller, which on a real task would move the arm "
            "between the learner's own steps; set the catch rate to 0"
        )
    # names are unique per owner, so a refusal never tells another experimenter's names
    owner_id = owner.id if owner is not None else None
    mine = Study.owner_id == owner_id if owner_id is not None else Study.owner_id.is_(None)
    if db.scalar(select(Study.id).where(Study.name == spec.name, mine)) is not None:
        raise Conflict(f"you have a study named {spec.name!r} already; pick another name")
    if spec.slug and db.scalar(select(Study).where(Study.slug == spec.slug)) is not None:
        raise Conflict(f"another study has the public link /s/{spec.slug}; pick another")
    study = Study(
        name=spec.name,
        task=spec.task,
        guidance=spec.guidance,
        instructions=spec.instructions or "",
        seed=spec.seed,
        slug=spec.slug or free_slug(db, spec.name),
        external_id_param=spec.external_id_param,
        recruit_cap=spec.recruit_cap,
        completion_code=spec.completion_code or None,
        completion_url=spec.completion_url or None,
        catch_rate=spec.catch_rate or None,
        trust_external_ids=spec.trust_external_ids,
        owner_id=owner_id,
    )
    study.conditions = [
        Condition(index=i, label=c.label, algo=c.algo, budget=c.budget, params=dict(c.params))
        for i, c in enumerate(spec.conditions or [])
    ]
    db.add(study)
    db.flush()
    add_participants(db, study, spec.n_participants)
    return study


def condition_params(condition: Condition) -> dict[str, int | float]:
    """A stored condition's parameters: complete and typed, as :class:`StudySpec` resolved
    them when the study was made (every reader takes them from here)."""
    return dict(condition.params or {})


def study_document(study: Study) -> dict[str, Any]:
    """A stored study in the schema it was created from (:class:`StudySpec`): the
    participants it has now, every condition with its budget and complete parameters."""
    return {
        "name": study.name,
        "task": study.task,
        "guidance": study.guidance,
        "conditions": [
            {
                "label": c.label,
                "algo": c.algo,
                "budget": c.budget,
                "params": condition_params(c),
            }
            for c in study.conditions
        ],
        "instructions": study.instructions,
        "n_participants": len(study.participants),
        "seed": study.seed,
        "slug": study.slug,
        "external_id_param": study.external_id_param or "PROLIFIC_PID",
        "recruit_cap": study.recruit_cap,
        "completion_code": study.completion_code,
        "completion_url": study.completion_url,
        "catch_rate": study.catch_rate or 0.0,
        "trust_external_ids": bool(study.trust_external_ids),
    }


def add_participants(db: Session, study: Study, count: int) -> list[Participant]:
    """Add ``count`` participants; each gets a fresh token and its stored order."""
    start = db.scalar(select(func.count()).where(Participant.study_id == study.id)) or 0
    made = []
    conditions = sorted(study.conditions, key=lambda c: c.index)
    for number in range(start, start + count):
        order = order_for(number, len(conditions))
        participant = Participant(study=study, number=number, token=new_token(), order=order)
        participant.trials = [
            Trial(position=pos, condition=conditions[idx]) for pos, idx in enumerate(order)
        ]
        db.add(participant)
        made.append(participant)
    db.flush()
    return made


def get_study(db: Session, study_id: int) -> Study:
    """The study with this id, or NotFound."""
    study = db.get(Study, study_id)
    if study is None:
        raise NotFound(f"no study with id {study_id}")
    return study


def find_study(db: Session, key: str) -> Study:
    """A study by id or by name (command-line use; a name two owners share: Conflict)."""
    study = db.get(Study, int(key)) if key.isdigit() else None
    if study is not None:
        return study
    named = db.scalars(select(Study).where(Study.name == key).order_by(Study.id).limit(2)).all()
    if not named:
        raise NotFound(f"no study with id or name {key!r}")
    if len(named) > 1:
        raise Conflict(f"several studies are named {key!r} (their owners differ); give its id")
    return named[0]


def slugify(name: str) -> str:
    """A study name as a link part: lower-case letters, digits and dashes."""
    slug = re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")
    return slug[:60] or "study"


def free_slug(db: Session, name: str) -> str:
    """``slugify(name)``, with a number appended if another study has it."""
    base = slugify(name)
    slug, n = base, 1
    while db.scalar(select(Study.id).where(Study.slug == slug)) is not None:
        n += 1
        slug = f"{base}-{n}"
    return slug


def trial_seed(trial: Trial) -> int:
    """The seed of a trial's learner (stored when its worker started; else as it will be)."""
    if trial.learner_seed is not None:
        return trial.learner_seed
    participant = trial.participant
    return learner_seed(participant.study.seed, participant.number, trial.position)


def learner_seed(study_seed: int, participant_number: int, position: int) -> int:
    """The seed of a trial's learner: one per study seed, participant and position."""
    return study_seed * 100_000 + participant_number * 10 + position


def participant_link(base_url: str, participant: Participant) -> str:
    """The link a participant opens."""
    return f"{base_url.rstrip('/')}/p/{participant.token}"

"""The demo of ``dualguide serve --demo``: an experimenter and a ready Reaching-Sim study.

Created once, on the first start with an empty database: an experimenter ``admin`` with
a random password (kept in ``<data_dir>/demo-admin.txt`` so later starts can print it
again) and an evaluative Reaching-Sim study with the three conditions of appendix 4.1
on short budgets (``DUALGUIDE_DEMO_BUDGET`` steps per trial, default 60).
"""

from __future__ import annotations

import os
import secrets
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.core.config import Settings
from app.models import Experimenter, Study
from app.services.studies import StudySpec, create_experimenter, create_study
from learners import catalog

DEMO_STUDY = "Demo: Reaching-Sim (evaluative)"
DEMO_USER = "admin"


@dataclass
class Demo:
    """What the demo start prints: the login and the demo study."""

    username: str
    password: str
    study: Study
    created: bool


def ensure_demo(db: Session, settings: Settings) -> Demo:
    """Create the demo on first start; afterwards return what exists."""
    cred = settings.data_dir / "demo-admin.txt"
    created = False
    if not cred.exists():
        password = secrets.token_urlsafe(9)
        create_experimenter(db, DEMO_USER, password)
        _write_private(cred, f"{DEMO_USER}\n{password}\n")
    username, password = cred.read_text().split("\n")[:2]
    study = db.scalar(select(Study).where(Study.name == DEMO_STUDY))
    if study is None and (db.scalar(select(func.count()).select_from(Study)) or 0) == 0:
        spec = StudySpec(
            name=DEMO_STUDY,
            task=catalog.REACHING_SIM.name,
            guidance=catalog.EVALUATIVE,
            budget=settings.demo_budget,
            n_participants=settings.demo_participants,
        )
        owner = db.scalar(select(Experimenter).where(Experimenter.username == username))
        study = create_study(db, spec, owner=owner)
        created = True
    if study is None:
        study = db.scalars(select(Study).order_by(Study.id)).first()
    return Demo(username=username, password=password, study=study, created=created)


def _write_private(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write(text)

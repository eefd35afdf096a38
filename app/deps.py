"""Dependencies routes share (also for the analysis page): a DB session and the login check.

    from app.deps import DbSession, LoggedIn, templates

    @router.get("/admin/studies/{study_id}/analysis")
    def page(request: Request, db: DbSession, user: LoggedIn): ...

``DbSession`` (``get_db`` with ``scope="function"``) commits when the handler returns,
before the response is sent, and rolls back on an error.
``LoggedIn`` (``require_experimenter``) answers 401 JSON to API calls and redirects pages to the login;
the login is a server-side row (``app.core.sessions``).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Annotated

from fastapi import Depends, Request
from fastapi.templating import Jinja2Templates
from sqlalchemy.orm import Session

import dualguide_data
from app.core.config import Settings
from app.core.csrf import session_token
from app.core.sessions import request_secret, session_user
from app.db import session_scope
from app.models import Experimenter

templates = Jinja2Templates(directory=str(dualguide_data.resource("templates")))


def add_template_folder(folder: Path) -> None:
    """Let the pages find templates in ``folder`` too, after ``templates/`` (a guidance
    plugin's partial: ``app.guidance.register``)."""
    searchpath = templates.env.loader.searchpath
    if str(folder) not in searchpath:
        searchpath.append(str(folder))


class NotLoggedIn(Exception):
    """The request needs an experimenter's login."""


def get_settings(request: Request) -> Settings:
    """The running server's settings."""
    return request.app.state.settings


def get_db(request: Request) -> Iterator[Session]:
    """A database session for one request (committed on success)."""
    with session_scope(request.app.state.sessions) as session:
        yield session


#: The session parameter type of a route: ``db: DbSession``. Ends (commits) *before* the
#: response is sent, so a client's next request already sees what this one wrote.
DbSession = Annotated[Session, Depends(get_db, scope="function")]


def require_experimenter(request: Request, db: DbSession) -> Experimenter:
    """The logged-in experimenter (a live server-side login row), or NotLoggedIn.

    Also puts the login's CSRF token where the pages' templates find it
    (``request.state.csrf_token``).
    """
    user = session_user(db, request_secret(request))
    if user is None:
        raise NotLoggedIn()
    request.state.csrf_token = session_token(request)
    return user


#: The logged-in experimenter as a route's parameter type: ``user: LoggedIn``.
LoggedIn = Annotated[Experimenter, Depends(require_experimenter)]

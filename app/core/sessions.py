"""Experimenter logins as server-side rows (DESIGN.md "Security").

The cookie ``dualguide_session`` carries a random secret; the database keeps only its
SHA-256 (``ExperimenterSession.id``), the experimenter and an expiry. A cookie is worth
something only while its row exists: logout deletes the row, a new password deletes every
row of that experimenter, and an expired row is deleted when it is next presented. So a
cookie copied before a logout is refused at once (unlike a signed cookie, which stays
valid until it expires).

Cookies are HttpOnly, SameSite=Lax, and Secure when ``Settings.secure_cookies``.
"""

from __future__ import annotations

import hashlib
import secrets
from datetime import timedelta

from fastapi import Request, Response
from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from app.core.config import Settings
from app.models import Experimenter, ExperimenterSession, as_utc, utcnow

#: The cookie of a logged-in experimenter.
SESSION_COOKIE = "dualguide_session"


def _row_id(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def open_session(db: Session, user: Experimenter, settings: Settings) -> str:
    """Store a new login of ``user``; returns the cookie value (shown to nobody else)."""
    secret = secrets.token_urlsafe(32)
    now = utcnow()
    # this experimenter's expired logins go now (others' when they are next presented)
    for old in db.scalars(
        select(ExperimenterSession).where(ExperimenterSession.experimenter_id == user.id)
    ):
        if as_utc(old.expires_at) <= now:
            db.delete(old)
    db.add(
        ExperimenterSession(
            id=_row_id(secret),
            experimenter_id=user.id,
            created_at=now,
            expires_at=now + timedelta(seconds=settings.session_max_age_s),
        )
    )
    db.flush()
    return secret


def session_user(db: Session, secret: str | None) -> Experimenter | None:
    """The experimenter whose live login ``secret`` is, or None (unknown, revoked, expired)."""
    if not secret or len(secret) > 200:
        return None
    row = db.get(ExperimenterSession, _row_id(secret))
    if row is None:
        return None
    if as_utc(row.expires_at) <= utcnow():
        db.delete(row)
        db.flush()
        return None
    return row.experimenter


def close_session(db: Session, secret: str | None) -> None:
    """Revoke one login (logout)."""
    if secret and len(secret) <= 200:
        db.execute(delete(ExperimenterSession).where(ExperimenterSession.id == _row_id(secret)))


def revoke_all(db: Session, experimenter_id: int) -> None:
    """Revoke every login of one experimenter (their password changed)."""
    db.execute(
        delete(ExperimenterSession).where(ExperimenterSession.experimenter_id == experimenter_id)
    )


def request_secret(request: Request) -> str | None:
    """The session cookie of ``request``, if any."""
    return request.cookies.get(SESSION_COOKIE)


def set_session_cookie(response: Response, secret: str, settings: Settings) -> None:
    """Hand the login to the browser (HttpOnly, SameSite=Lax, Secure when configured)."""
    response.set_cookie(
        SESSION_COOKIE,
        secret,
        max_age=int(settings.session_max_age_s),
        httponly=True,
        samesite="lax",
        secure=settings.secure_cookies,
        path="/",
    )


def clear_session_cookie(response: Response, settings: Settings) -> None:
    """Tell the browser to forget the login cookie."""
    response.delete_cookie(
        SESSION_COOKIE, path="/", httponly=True, samesite="lax", secure=settings.secure_cookies
    )

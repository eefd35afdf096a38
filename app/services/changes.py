"""Which participants' pages have something new: the change feed behind server-sent events.

A participant's page listens on ``/p/<token>/api/events`` (``app.routes.events``) instead
of polling. Workers are other processes (or machines), so a commit cannot be announced in
memory; one watcher per web process looks at the database instead, cheaply:

1. every ``interval_s`` it asks SQLite for ``PRAGMA data_version``, which changes when any
   other connection (any process) has committed (on other databases this step is skipped);
2. only then does it read one signature row per watched participant (phase, position,
   the current trial's status and steps, its newest query and its answer count), and wakes
   the listeners whose signature changed. Each of those reads its own state once.

So a new query reaches its page one ``interval_s`` (10 ms on SQLite) plus one state read after its
commit, and a commit elsewhere costs the other pages nothing. The reads run on the event
loop on the poll engine's single connection, as the state poll's do.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Iterable
from typing import Any

from sqlalchemy import bindparam, func, select
from sqlalchemy.engine import Engine

from app.db import DataVersion
from app.models import Participant, Query, Response, Trial

log = logging.getLogger("dualguide.changes")

_p, _t, _q, _r = Participant.__table__, Trial.__table__, Query.__table__, Response.__table__


def _signature_statement():  # noqa: ANN202 (a Core select)
    newest = (
        select(func.max(_q.c.id)).where(_q.c.trial_id == _t.c.id).correlate(_t).scalar_subquery()
    )
    answers = (
        select(func.count(_r.c.id))
        .select_from(_r.join(_q, _q.c.id == _r.c.query_id))
        .where(_q.c.trial_id == _t.c.id)
        .correlate(_t)
        .scalar_subquery()
    )
    return (
        select(
            _p.c.token,
            _p.c.phase,
            _p.c.current_position,
            _t.c.status,
            _t.c.steps_done,
            newest,
            answers,
        )
        .select_from(
            _p.outerjoin(
                _t,
                (_t.c.participant_id == _p.c.id) & (_t.c.position == _p.c.current_position),
            )
        )
        .where(_p.c.token.in_(bindparam("tokens", expanding=True)))
    )


_SIGNATURES = _signature_statement()


class ChangeFeed:
    """Wakes the listeners of participants whose state changed in the database.

    engine: the connection to watch on (the app's poll engine: one connection, the loop's).
    interval_s: how often to look; by default 10 ms on SQLite (a pragma of about 40
        microseconds, the signatures read only after a commit) and 25 ms elsewhere (where
        every look reads the signatures).
    """

    def __init__(self, engine: Engine, interval_s: float | None = None) -> None:
        self.engine = engine
        self._sqlite = engine.url.get_backend_name() == "sqlite"
        self.interval_s = (
            interval_s if interval_s is not None else (0.01 if self._sqlite else 0.025)
        )
        self._listeners: dict[str, set[asyncio.Event]] = {}
        self._signatures: dict[str, tuple[Any, ...]] = {}
        self._task: asyncio.Task | None = None
        self._data_version = DataVersion(engine) if self._sqlite else None

    def subscribe(self, token: str) -> asyncio.Event:
        """An event set whenever ``token``'s state may have changed (``unsubscribe`` after)."""
        event = asyncio.Event()
        self._listeners.setdefault(token, set()).add(event)
        if self._task is None or self._task.done():
            self._task = asyncio.get_running_loop().create_task(self._watch(), name="changes")
        return event

    def unsubscribe(self, token: str, event: asyncio.Event) -> None:
        """Stop waking ``event``; the watcher stops when nobody listens."""
        listeners = self._listeners.get(token)
        if listeners is not None:
            listeners.discard(event)
            if not listeners:
                del self._listeners[token]
                self._signatures.pop(token, None)

    @property
    def listeners(self) -> int:
        """How many pages listen now."""
        return sum(len(v) for v in self._listeners.values())

    async def stop(self) -> None:
        """Stop the watcher (the app's shutdown)."""
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task

    async def _watch(self) -> None:
        while self._listeners:
            try:
                if self._committed():
                    self._wake(self._changed(list(self._listeners)))
            except Exception:  # the database may be restarting: look again next time
                log.exception("change feed check failed")
            await asyncio.sleep(self.interval_s)

    def _committed(self) -> bool:
        """Whether anything was committed since the last look (always True off SQLite)."""
        return self._data_version is None or self._data_version.changed()

    def _changed(self, tokens: list[str]) -> Iterable[str]:
        with self.engine.connect() as conn:
            rows = conn.execute(_SIGNATURES, {"tokens": tokens}).all()
        changed = []
        for row in rows:
            signature = tuple(row[1:])
            if self._signatures.get(row.token) != signature:
                self._signatures[row.token] = signature
                changed.append(row.token)
        return changed

    def _wake(self, tokens: Iterable[str]) -> None:
        for token in tokens:
            for event in self._listeners.get(token, ()):
                event.set()

"""Server-sent events for a participant's page: the state pushed as it changes.

``GET /p/<token>/api/events`` answers ``text/event-stream``: an ``event: state`` with the
state (the same JSON as ``/api/state``) at once and again whenever it changes (a new
query, an answer, the robot's progress, the trial's end, a withdrawal), found by the
change feed (:mod:`app.services.changes`). A comment line every ``PING_S`` keeps proxies
from closing the stream; while it is open the participant counts as present (their
robot is not paused). The page falls back to polling ``/api/state`` whenever the
stream is down (``static/participant.js``).
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from typing import Any

from anyio import to_thread
from fastapi import APIRouter, Request
from sse_starlette import EventSourceResponse, ServerSentEvent

from app.routes.participants import _apply_writes, _poll_engine, _threads, state_etag
from app.services import poll
from app.services.changes import ChangeFeed

router = APIRouter(tags=["participant"])

#: seconds between keep-alive comments (and presence marks) on a quiet stream
PING_S = 5.0


def change_feed(request: Request) -> ChangeFeed:
    """The app's change feed (made on first use, on the poll engine)."""
    state = request.app.state
    feed = getattr(state, "change_feed", None)
    if feed is None:
        feed = state.change_feed = ChangeFeed(_poll_engine(request))
    return feed


# Not in the OpenAPI schema: a stream that never ends is no operation a generated client
# (the fuzzing bench, schemathesis) can call and check.
@router.get("/p/{token}/api/events", include_in_schema=False)
async def events(token: str, request: Request) -> EventSourceResponse:
    """The participant's state as server-sent events (404 for an unknown link)."""
    first = await _read(request, token)  # (NotFound before the stream opens)
    return EventSourceResponse(
        _stream(request, token, first),
        ping=PING_S,
        headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
    )


async def _read(request: Request, token: str) -> tuple[dict[str, Any], int | None]:
    """The state and current trial id, with the poll's writes committed (as /api/state)."""
    with _poll_engine(request).connect() as conn:
        answer, trial_id, writes = poll.read_state(conn, token)
    if writes:
        engine = request.app.state.engine
        await to_thread.run_sync(_apply_writes, engine, writes, limiter=_threads(request))
    return answer, trial_id


async def _stream(
    request: Request, token: str, first: tuple[dict[str, Any], int | None]
) -> AsyncIterator[ServerSentEvent]:
    feed = change_feed(request)
    wake = feed.subscribe(token)
    supervisor = getattr(request.app.state, "supervisor", None)
    last_tag = None
    answer, trial_id = first
    try:
        while True:
            body = json.dumps(answer, separators=(",", ":"))
            tag = state_etag(body.encode())
            if tag != last_tag:
                last_tag = tag
                yield ServerSentEvent(data=body, event="state", id=tag)
            if trial_id is not None and supervisor is not None:
                supervisor.touch(trial_id)
            try:
                await asyncio.wait_for(wake.wait(), timeout=PING_S)
            except TimeoutError:
                pass
            wake.clear()
            if await request.is_disconnected():
                return
            answer, trial_id = await _read(request, token)
    finally:
        feed.unsubscribe(token, wake)

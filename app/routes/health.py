"""``/healthz``: whether this server answers, and whether its trial workers are ready.

For a load balancer, a process supervisor or a deployment script: ``workers`` is
"starting" while the worker fork server imports the learner stack and warms it up (a few
seconds after the server starts; a trial started meanwhile waits for it), "ready" after,
"standby" in a server process that does not supervise trials (another holds the
supervision lock) and "off" where trial workers are not started. Public, without any study data; the status is 200 either way (the
server itself is up), 503 with ``?ready=1`` until the workers are ready.
"""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

router = APIRouter(tags=["health"])


@router.get("/healthz")
def healthz(request: Request, ready: bool = False) -> JSONResponse:
    """Up, and the trial workers' state ("starting", "ready", "standby" or "off")."""
    workers = request.app.state.supervisor.workers_state()
    status = 503 if ready and workers == "starting" else 200
    return JSONResponse(
        {"status": "ok", "workers": workers},
        status_code=status,
        headers={"Cache-Control": "no-store"},
    )

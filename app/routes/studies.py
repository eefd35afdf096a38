"""Experimenter pages: the study list, creating a study, the live dashboard, withdrawing.

Every experimenter sees only their own studies and those they were added to
(``app.services.access``); every state-changing request carries the CSRF token
(``app.core.csrf``); links shown use the configured public URL, never the request's Host.
"""

from __future__ import annotations

import time
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Form, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from pydantic import ValidationError

from app import guidance
from app.contracts import protocol
from app.core.config import Settings
from app.core.csrf import csrf_protect
from app.core.errors import Invalid, NotFound, StudyError
from app.core.text import Text
from app.deps import DbSession, LoggedIn, get_settings, templates
from app.models import Experimenter, Study
from app.services import flow, next_query, recruit, robot
from app.services.access import (
    add_collaborator,
    collaborators,
    participant_for,
    study_for,
    visible_studies,
)
from app.services.progress import study_progress
from app.services.studies import (
    MAX_CONDITIONS,
    ConditionSpec,
    StudyRequest,
    condition_params,
    create_study,
    participant_link,
)
from app.status import Phase
from learners import catalog

router = APIRouter(tags=["studies"], dependencies=[Depends(csrf_protect)])


def _defaults(tasks: dict[str, str] | None = None) -> dict[str, Any]:
    """Defaults the creation form fills in when task, guidance or an algorithm changes."""
    kinds = guidance.TYPES.values()
    tasks = protocol.TASKS if tasks is None else tasks
    return {
        "conditions": {
            g.name: [{"label": p.label, "algo": p.algo} for p in g.conditions] for g in kinds
        },
        "budgets": {t: {g.name: g.default_budget(t) for g in kinds} for t in tasks},
        "instructions": {t: {g.name: g.instructions(t) for g in kinds} for t in tasks},
        "algos": {g.name: list(g.algos) for g in kinds},
        "units": {g.name: g.budget_unit for g in kinds},
        "params": {
            t: {a: format_params(g.params(t, a, None)) for g in kinds for a in g.algos}
            for t in tasks
        },
        "rows": MAX_CONDITIONS,
    }


def format_params(params: dict[str, Any]) -> str:
    """Parameters as the form shows them: ``k=3, c=0.5``."""
    return ", ".join(
        f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in params.items()
    )


def parse_params(text: str) -> dict[str, str]:
    """The form's ``k=3, c=0.5`` as names and values (typed and range-checked by the catalog)."""
    out: dict[str, str] = {}
    for part in text.replace(";", ",").split(","):
        if not part.strip():
            continue
        name, sep, value = part.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise Invalid(f"parameters are written name=value, separated by commas (got {part!r})")
        out[name.strip()] = value.strip()
    return out


def _form_conditions(values: dict[str, str]) -> list[ConditionSpec]:
    """The conditions the form's rows hold (a row without a label is unused)."""
    conditions = []
    for i in range(MAX_CONDITIONS):
        label = values.get(f"label_{i}", "").strip()
        if label:
            conditions.append(
                ConditionSpec(
                    label=label,
                    algo=values.get(f"algo_{i}", ""),
                    budget=int(values.get(f"budget_{i}") or 0),
                    params=parse_params(values.get(f"params_{i}", "")),
                )
            )
    return conditions


@router.get("/admin", response_class=HTMLResponse)
def study_list(
    request: Request,
    db: DbSession,
    user: LoggedIn,
) -> HTMLResponse:
    """All studies with their participant counts."""
    studies = visible_studies(db, user)
    rows = []
    for s in studies:
        done = sum(1 for p in s.participants if p.phase == Phase.DONE)
        rows.append({"study": s, "n": len(s.participants), "done": done})
    return templates.TemplateResponse(request, "admin/studies.html", {"rows": rows, "user": user})


@router.get("/admin/studies/new", response_class=HTMLResponse)
def new_study_page(request: Request, user: LoggedIn) -> HTMLResponse:
    """The study creation form, pre-filled with the appendix's defaults."""
    return _form(request, user, None, {})


def _form(
    request: Request, user: Experimenter, error: str | None, values: dict, status: int = 200
) -> HTMLResponse:
    # Reaching-Real / Placing-Real only where a robot arm is configured (settings.robot).
    tasks = protocol.offered_tasks(bool(get_settings(request).robot))
    context = {
        "user": user,
        "error": error,
        "values": values,
        "tasks": tasks,
        "kinds": guidance.TYPES,
        "rows": MAX_CONDITIONS,
        "defaults": _defaults(tasks),
    }
    return templates.TemplateResponse(request, "admin/new_study.html", context, status_code=status)


def _create(db: Any, spec: Any, user: Experimenter, settings: Any) -> Any:
    """Store a study; a real task's checks (robot configured, its pool) from the settings."""
    return create_study(
        db,
        spec,
        owner=user,
        robot_configured=bool(settings.robot),
        robot_pool=lambda task: robot.pool_problem(settings, task),
    )


@router.post("/admin/studies")
async def create_study_from_form(
    request: Request,
    db: DbSession,
    user: LoggedIn,
) -> Response:
    """Create the study from the form, then show its dashboard."""
    form = await request.form()
    values = {k: str(v) for k, v in form.items()}
    try:
        conditions = _form_conditions(values)
        spec = StudyRequest(
            name=values.get("name", "").strip(),
            task=values.get("task", ""),
            guidance=values.get("guidance", ""),
            conditions=conditions or None,
            instructions=values.get("instructions", ""),
            n_participants=int(values.get("n_participants") or 0),
            seed=int(values.get("seed") or 0),
            slug=values.get("slug", "").strip() or None,
            external_id_param=values.get("external_id_param", "").strip() or "PROLIFIC_PID",
            recruit_cap=int(values["recruit_cap"]) if values.get("recruit_cap") else None,
            completion_code=values.get("completion_code", "").strip() or None,
            completion_url=values.get("completion_url", "").strip() or None,
            catch_rate=float(values.get("catch_rate") or 0),
            trust_external_ids=values.get("trust_external_ids") == "on",
        )
        study = _create(db, spec, user, get_settings(request))
    except ValidationError as exc:
        message = "; ".join(
            f"{'.'.join(map(str, e['loc'])) or 'form'}: {e['msg']}" for e in exc.errors()
        )
        return _form(request, user, message, values, status=422)
    except ValueError as exc:
        return _form(request, user, f"not a number: {exc}", values, status=422)
    except StudyError as exc:
        return _form(request, user, exc.message, values, status=exc.status)
    return RedirectResponse(f"/admin/studies/{study.id}", status_code=303)


@router.post("/admin/api/studies")
def create_study_api(
    spec: StudyRequest,
    request: Request,
    db: DbSession,
    user: LoggedIn,
) -> dict[str, Any]:
    """Create a study from JSON; answers its id and participant links."""
    study = _create(db, spec, user, get_settings(request))
    base = get_settings(request).link_base()
    return {
        "id": study.id,
        "links": [participant_link(base, p) for p in study.participants],
        "public_link": recruit.public_link(base, study),
    }


@router.get("/admin/studies/{study_id}", response_class=HTMLResponse)
def dashboard(
    study_id: int,
    request: Request,
    db: DbSession,
    user: LoggedIn,
) -> HTMLResponse:
    """The study's live dashboard: links, progress per participant, exports."""
    study = study_for(db, study_id, user)
    progress = study_progress(db, study, get_settings(request).link_base())
    context = {
        "user": user,
        "study": study,
        "progress": progress,
        "collaborators": collaborators(db, study),
        "is_owner": study.owner_id in (None, user.id),
        "unit": guidance.get(study.guidance).budget_unit,
        "task_name": protocol.TASK_TITLES[study.task],
        "robot_task": catalog.task(study.task).real,
        "robot_stopped": robot.is_stopped(get_settings(request)),
        "params": {c.id: format_params(condition_params(c)) for c in study.conditions},
        "clips_ready": clips_ready(study, get_settings(request)),
        "first_ready": first_ready(db, study, get_settings(request)),
    }
    return templates.TemplateResponse(request, "admin/dashboard.html", context)


def clips_ready(study: Study, settings: Settings) -> dict[str, Any] | None:
    """How many of the study's candidate clips this machine has drawn (preference studies
    on a simulated task; ``app.workers.prepare_clips``), or None where that does not apply."""
    from app.workers.prepare_clips import iter_tasks, read_status

    if not iter_tasks([study]) or not (settings.prepare_clips and settings.clip_cache):
        return None
    return read_status(study.task, settings.cache) or {"done": 0, "total": 0, "percent": 0}


def first_ready(db: Any, study: Study, settings: Settings) -> dict[str, int] | None:
    """Of the participants yet to start, how many have their first query made ahead
    (``app.workers.first_query``); None when none is yet to start."""
    made, todo = next_query.first_queries(db, study.id, settings)
    if not made and not todo:
        return None
    return {"made": len(made), "waiting": len(made) + len(todo)}


@router.get("/admin/api/studies/{study_id}/progress")
def progress(
    study_id: int,
    request: Request,
    db: DbSession,
    user: LoggedIn,
) -> dict[str, Any]:
    """Live progress of every participant (the dashboard polls this)."""
    return study_progress(db, study_for(db, study_id, user), get_settings(request).link_base())


def _robot_operator(request: Request, db: DbSession, user: LoggedIn) -> Experimenter:
    """The experimenter if they may STOP and release the arm (``robot.may_operate``): an
    admin, or an experimenter of a study on the arm; 404 for anyone else."""
    if not robot.may_operate(db, user):
        raise NotFound(f"nothing at {request.url.path}")
    return user


RobotOperator = Annotated[Experimenter, Depends(_robot_operator)]


@router.post("/admin/api/robot/stop")
def robot_stop(request: Request, user: RobotOperator) -> dict:
    """STOP: the arm stops within one step; no trial moves it until resumed."""
    settings = get_settings(request)
    if not settings.robot:
        raise Invalid("no robot arm is configured on this server (setting robot)")
    at = robot.request_stop(settings)
    robot.log_operation(user, "STOP", at)
    return {"stopped": True, "at": at}


@router.post("/admin/api/robot/resume")
def robot_resume(request: Request, user: RobotOperator) -> dict:
    """Release the STOP: the paused trial on the arm resumes from its checkpoint."""
    robot.clear_stop(get_settings(request))
    robot.log_operation(user, "release", time.time())
    return {"stopped": False}


@router.post("/admin/api/participants/{participant_id}/withdraw")
def withdraw(
    participant_id: int,
    db: DbSession,
    user: LoggedIn,
) -> dict[str, Any]:
    """Withdraw a participant: their link shows a notice and their robot stops."""
    participant = participant_for(db, participant_id, user)
    flow.withdraw(db, participant)
    return {"id": participant.id, "phase": participant.phase}


@router.post("/admin/studies/{study_id}/collaborators")
def add_collaborator_form(
    study_id: int,
    db: DbSession,
    username: Annotated[Text, Form(max_length=80)],
    user: LoggedIn,
) -> RedirectResponse:
    """The owner lets another experimenter open this study (the dashboard's form)."""
    add_collaborator(db, study_for(db, study_id, user), user, username)
    return RedirectResponse(f"/admin/studies/{study_id}", status_code=303)

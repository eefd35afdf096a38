"""Studies as files: ``study create --file study.json`` and ``study show`` (the same schema).

A study's configuration (task, guidance type, its 2-6 conditions with their budgets and
parameters, instructions, participants, seed) can be kept in version control and created
again on another server; the schema is the API's (``POST /admin/api/studies``,
:class:`app.services.studies.StudyRequest`), and ``study show`` prints a stored study in it.
``study create`` also makes each participant's first query ahead (``study prepare`` for a
study made in the browser): Start then shows it at once, even the moment the server starts
(:mod:`app.workers.first_query`); for a preference study it first draws every clip its
learners can ask about into the machine's clip cache (:mod:`app.workers.prepare_clips`),
so its first participant does not wait on the drawing either.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from app.cli._app import cli
from app.cli.server_commands import DATA_DIR_HELP, _sessions
from app.services.robot import pool_problem

study_cli = typer.Typer(help="Studies as JSON files (the API's schema).", no_args_is_help=True)
cli.add_typer(study_cli, name="study")


@study_cli.command("create")
def study_create(
    file: Path = typer.Option(..., exists=True, dir_okay=False, help="Study JSON file."),
    data_dir: Path = typer.Option(None, help=DATA_DIR_HELP),
    base_url: str = typer.Option(
        None, help="Address the server is reached at (default: DUALGUIDE_PUBLIC_URL)."
    ),
    owner: str = typer.Option(
        None,
        help="Username of the experimenter it belongs to (default: the first admin; "
        "refused if there is none).",
    ),
    prepare: bool = typer.Option(
        True,
        help="Make each participant's first query now, a preference study's clips first "
        "(as `study prepare`).",
    ),
) -> None:
    """Create a study from a JSON file; prints its id and the participant links."""
    from pydantic import ValidationError

    from app.core.errors import StudyError
    from app.db import session_scope
    from app.services.studies import StudyRequest, create_study, participant_link

    try:
        spec = StudyRequest.model_validate(json.loads(file.read_text()))
    except json.JSONDecodeError as exc:
        raise typer.BadParameter(f"{file} is not JSON: {exc}", param_hint="--file") from None
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(map(str, e['loc'])) or 'study'}: {e['msg']}" for e in exc.errors()
        )
        raise typer.BadParameter(problems, param_hint="--file") from None
    except ValueError as exc:  # an integer of thousands of digits (Python's own limit)
        raise typer.BadParameter(f"{file}: {exc}", param_hint="--file") from None
    settings, sessions = _sessions(data_dir, must_exist=False)
    base_url = base_url or settings.link_base()
    try:
        with session_scope(sessions) as db:
            study = create_study(
                db,
                spec,
                owner=_experimenter(db, owner) if owner else _first_admin(db),
                robot_configured=bool(settings.robot),  # real tasks need DUALGUIDE_ROBOT
                robot_pool=lambda task: pool_problem(settings, task),
            )
            study_id = study.id
            lines = [f"study {study.id} {study.name!r}: {len(study.participants)} participants"]
            lines += [
                f"{p.number + 1}\t{participant_link(base_url, p)}" for p in study.participants
            ]
    except StudyError as exc:
        raise typer.BadParameter(exc.message, param_hint="--file") from None
    except OverflowError:  # as the API answers it (a number beyond what the database stores)
        raise typer.BadParameter(
            "invalid request: a number in the request is out of range", param_hint="--file"
        ) from None
    typer.echo("\n".join(lines))  # once committed
    if prepare:
        _prepare(settings, sessions, study_id)


@study_cli.command("prepare")
def study_prepare(
    study: str = typer.Option(..., help="Study id or name."),
    data_dir: Path = typer.Option(None, help=DATA_DIR_HELP),
) -> None:
    """Make each participant's first query now, so that Start shows it at once.

    For the first trial of every participant yet to start; one made already under the
    server's settings is kept. A preference study's candidate clips are drawn into the
    machine's clip cache first (minutes, once per machine; its queries then copy them).
    Run with the server's settings (``DUALGUIDE_*``).
    """
    from app.core.errors import StudyError
    from app.services.studies import find_study

    settings, sessions = _sessions(data_dir)
    with sessions() as db:
        try:
            study_id = find_study(db, study).id
        except StudyError as exc:
            raise typer.BadParameter(exc.message, param_hint="--study") from None
    _prepare(settings, sessions, study_id)


def _prepare(settings, sessions, study_id: int) -> None:  # noqa: ANN001
    """Draw a preference study's clips into the machine's cache, then make its first
    queries ahead, with progress bars; says what it did."""
    import time

    from rich.progress import Progress

    from app.services.next_query import first_queries
    from app.workers.first_query import prepare

    _prepare_clips(settings, sessions, study_id)
    with sessions() as db:
        _, todo = first_queries(db, study_id, settings)
    if not todo:
        typer.echo("first queries: all made already")
        return
    began = time.monotonic()
    with Progress(transient=True) as progress:
        bar = progress.add_task("making each participant's first query", total=len(todo))
        counts = prepare(
            settings, sessions, todo, advance=lambda _trial, _outcome: progress.advance(bar)
        )
    took = time.monotonic() - began
    typer.echo(
        f"first queries: {counts['made']} made in {took:.0f} s"
        + (f", {counts['skipped']} not needed" if counts["skipped"] else "")
        + (f", {counts['failed']} failed (their workers make them)" if counts["failed"] else "")
    )


def _prepare_clips(settings, sessions, study_id: int) -> None:  # noqa: ANN001
    """The candidate clips of a preference study's methods into the machine's clip cache
    (``app.workers.prepare_clips``; what the server would draw in the background), unless
    the server keeps no cache, draws none (``DUALGUIDE_CLIP_CACHE``,
    ``DUALGUIDE_PREPARE_CLIPS``) or runs its trials on Ray (their machines have their own
    caches). Clips already cached are not drawn again; a drawing that fails is reported,
    and the first queries are made anyway (their clips then drawn as they are asked)."""
    from rich.progress import Progress

    from app.models import Study
    from app.workers import prepare_clips
    from learners.preference.query_strategies import METHODS

    if not (settings.prepare_clips and settings.clip_cache) or settings.executor != "local":
        return
    with sessions() as db:
        study = db.get(Study, study_id)
        tasks = prepare_clips.iter_tasks([study])
        methods = tuple(dict.fromkeys(c.algo for c in study.conditions if c.algo in METHODS))
    for task in tasks if methods else ():
        try:
            with Progress(transient=True) as progress:
                bar = progress.add_task(f"{task}: drawing the preference clips", total=None)
                counts = prepare_clips.prepare(
                    task,
                    methods=methods,
                    max_frames=settings.clip_max_frames,
                    cache_dir=settings.cache,
                    progress=lambda n, total, bar=bar: progress.update(
                        bar, completed=n, total=total
                    ),
                    config=prepare_clips.server_config(
                        task, settings.preference_pool_size, settings.cache
                    ),
                )
        except Exception as exc:  # noqa: BLE001 (the study is made; the clips are drawn later)
            typer.echo(
                f"WARNING: drawing {task}'s preference clips failed ({exc}); they are drawn "
                "as the trials ask for them",
                err=True,
            )
            continue
        typer.echo(
            f"{task} preference clips: {counts['drawn']} drawn, {counts['cached']} already cached"
        )


def _experimenter(db, username: str):  # noqa: ANN001, ANN202 (Session -> Experimenter)
    from sqlalchemy import select

    from app.models import Experimenter

    user = db.scalar(select(Experimenter).where(Experimenter.username == username))
    if user is None:
        raise typer.BadParameter(f"no experimenter {username!r}", param_hint="--owner")
    return user


def _first_admin(db):  # noqa: ANN001, ANN202 (Session -> Experimenter)
    from sqlalchemy import select

    from app.models import Experimenter

    query = select(Experimenter).where(Experimenter.is_admin).order_by(Experimenter.id)
    user = db.scalars(query.limit(1)).first()
    if user is None:
        raise typer.BadParameter(
            "no admin to own the study: give --owner USERNAME, or make an admin first "
            "(dualguide admin create --admin --username NAME)",
            param_hint="--owner",
        )
    return user


@study_cli.command("show")
def study_show(
    study: str = typer.Option(..., help="Study id or name."),
    data_dir: Path = typer.Option(None, help=DATA_DIR_HELP),
) -> None:
    """Print a stored study as JSON in the schema ``study create`` reads."""
    from app.core.errors import StudyError
    from app.services.studies import find_study, study_document

    _, sessions = _sessions(data_dir)
    with sessions() as db:
        try:
            found = find_study(db, study)
        except StudyError as exc:
            raise typer.BadParameter(exc.message, param_hint="--study") from None
        typer.echo(json.dumps(study_document(found), indent=2))

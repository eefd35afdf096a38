"""Study-server commands: ``serve``, ``links``, ``bot``, ``export`` and ``admin create``."""

from __future__ import annotations

from pathlib import Path

import typer

from app.cli._app import cli

admin_cli = typer.Typer(help="Experimenter accounts.", no_args_is_help=True)
cli.add_typer(admin_cli, name="admin")

DATA_DIR_HELP = "Folder for the database, clips and checkpoints (DUALGUIDE_DATA_DIR)."


def _settings(data_dir: Path | None):  # noqa: ANN202 (lazy import keeps --help fast)
    from app.core.config import load_settings

    return load_settings(data_dir=data_dir)


def _sessions(data_dir: Path | None, must_exist: bool = True):  # noqa: ANN202
    from app.db import make_engine, make_sessionmaker, upgrade_to_head

    if must_exist and data_dir is not None and not data_dir.is_dir():
        raise typer.BadParameter(f"no study database in {data_dir}", param_hint="--data-dir")
    settings = _settings(data_dir)
    db_file = settings.data_dir / "dualguide.db"
    if must_exist and settings.database_url.endswith(str(db_file)) and not db_file.exists():
        raise typer.BadParameter(
            f"no study database in {settings.data_dir}", param_hint="--data-dir"
        )
    upgrade_to_head(settings.database_url)
    return settings, make_sessionmaker(make_engine(settings.database_url))


@cli.command()
def serve(
    host: str = typer.Option("127.0.0.1", help="Address to listen on."),
    port: int = typer.Option(8000, min=1, max=65535, help="Port to listen on."),
    data_dir: Path = typer.Option(None, help=DATA_DIR_HELP),
    demo: bool = typer.Option(
        False, help="Create a ready demo study on first start and print its links."
    ),
) -> None:
    """Start the study server (and its learner workers)."""
    from app.workers.fork_server import start_early

    settings = _settings(data_dir)
    # the workers' fork server imports the learner stack while this process imports the
    # web application (the two start-ups overlap; the supervisor waits for it later)
    start_early(settings)

    import uvicorn

    from app.core.http_protocols import HeadCapProtocol
    from app.db import session_scope
    from app.main import create_app
    from app.services.demo import ensure_demo
    from app.services.studies import participant_link

    listen = f"http://{'127.0.0.1' if host in ('0.0.0.0', '::') else host}:{port}"
    if not settings.public_url:  # links and the CSRF origin: where it listens, never a Host
        if host not in ("127.0.0.1", "localhost", "::1"):
            typer.echo(
                "WARNING: listening beyond loopback without DUALGUIDE_PUBLIC_URL: links "
                f"will read {listen}; set it to the address participants use",
                err=True,
            )
        settings = settings.model_copy(update={"public_url": listen})
    web = create_app(settings)
    base = settings.public_url
    typer.echo(f"dualguide study server on {listen}  (links: {base}, data: {settings.data_dir})")
    problem = getattr(web.state, "storage_problem", None)
    if problem:  # every page shows it (503) until the folder is fixed and the server restarted
        typer.echo(f"ERROR: {problem}", err=True)
    if demo and not problem:
        with session_scope(web.state.sessions) as db:
            info = ensure_demo(db, settings)
            study = info.study
            typer.echo(
                f"experimenter login: {base}/admin/login  user {info.username}  password {info.password}"
            )
            if study is not None:
                typer.echo(
                    f"study {study.id} {study.name!r}{' (created)' if info.created else ''}: participant links"
                )
                for p in study.participants:
                    typer.echo(f"  {p.number + 1:>3}  {participant_link(base, p)}")
    # no Server banner; X-Forwarded-* only from DUALGUIDE_TRUSTED_PROXIES (the app's own
    # middleware), never uvicorn's default trust of 127.0.0.1; request heads capped as read
    uvicorn.run(
        web,
        host=host,
        port=port,
        http=HeadCapProtocol,
        log_level="warning",
        server_header=False,
        proxy_headers=False,
    )


@cli.command()
def links(
    data_dir: Path = typer.Option(None, help=DATA_DIR_HELP),
    study: str = typer.Option(None, help="Study id or name (default: all studies)."),
    base_url: str = typer.Option(
        None, help="Address the server is reached at (default: DUALGUIDE_PUBLIC_URL)."
    ),
) -> None:
    """Print each study's public link (online recruitment) and its participant links."""
    from sqlalchemy import select

    from app.core.errors import StudyError
    from app.models import Study
    from app.services.recruit import public_link
    from app.services.studies import find_study, participant_link

    settings, sessions = _sessions(data_dir)
    base_url = base_url or settings.link_base()
    with sessions() as db:
        try:
            studies = (
                [find_study(db, study)]
                if study
                else db.scalars(select(Study).order_by(Study.id)).all()
            )
        except StudyError as exc:
            raise typer.BadParameter(exc.message, param_hint="--study") from None
        if not studies:
            typer.echo("no studies yet")
        for s in studies:
            typer.echo(f"# study {s.id}: {s.name}")
            public = public_link(base_url, s)
            if public:
                typer.echo(f"public\t{public}")
            for p in s.participants:
                typer.echo(f"{p.number + 1}\t{p.phase}\t{participant_link(base_url, p)}")


@cli.command()
def bot(
    url: str = typer.Option("http://127.0.0.1:8000", help="The server's address."),
    link: list[str] = typer.Option(..., help="A participant link (or token); repeat for several."),
    teacher: str = typer.Option("oracle", help="oracle | random"),
    timeout: float = typer.Option(600.0, help="Give up after this many seconds per participant."),
    seed: int = typer.Option(0, help="Seed of the random teacher."),
    comment: str = typer.Option(
        None, help="The survey comment the bot submits (default: 'bot (TEACHER)')."
    ),
) -> None:
    """A scripted participant: does what the page does, through the survey."""
    from concurrent.futures import ThreadPoolExecutor

    from app.bot import BotError, run_bot

    if teacher not in ("oracle", "random"):
        raise typer.BadParameter("choose oracle or random", param_hint="--teacher")

    def one(i_link: tuple[int, str]):  # noqa: ANN202
        i, one_link = i_link
        return run_bot(
            url, one_link, teacher=teacher, timeout_s=timeout, seed=seed + i, comment=comment
        )

    failed = 0
    with ThreadPoolExecutor(max_workers=max(1, len(link))) as pool:
        futures = [pool.submit(one, item) for item in enumerate(link)]
        for item, future in zip(link, futures, strict=True):
            try:
                rep = future.result()
            except BotError as exc:
                failed += 1
                typer.echo(f"FAILED {item}: {exc}", err=True)
            except OSError as exc:
                failed += 1
                typer.echo(f"FAILED {item}: cannot reach {url} ({exc})", err=True)
            else:
                typer.echo(
                    f"done {rep.token[:8]}…: {rep.trials} trials, {len(rep.answers)} answers, "
                    f"{rep.clips_fetched} clips, {rep.seconds:.1f} s"
                )
    if failed:
        raise typer.Exit(1)


@cli.command()
def export(
    data_dir: Path = typer.Option(None, help=DATA_DIR_HELP),
    what: str = typer.Option(..., help="survey | responses | trials (CSV) | dataset"),
    out: Path = typer.Option(
        ..., help="CSV file to write; for --what dataset, the folder to write into."
    ),
    study: str = typer.Option(None, help="Study id or name (default: all studies)."),
    format: str = typer.Option(  # noqa: A002 (the option's name)
        "minari",
        help="--what dataset: minari (a Minari dataset per study, in the datasets folder "
        "--out) | parquet (OUT/study-<id>/transitions.parquet and answers.parquet).",
    ),
) -> None:
    """Write one of the CSV exports, or a study's steps and answers as a dataset."""
    from app.core.errors import StudyError
    from app.services.exports import EXPORTS, export_csv
    from app.services.studies import find_study

    if what not in (*EXPORTS, "dataset"):
        raise typer.BadParameter(
            f"choose one of {', '.join(EXPORTS)}, dataset", param_hint="--what"
        )
    settings, sessions = _sessions(data_dir)
    with sessions() as db:
        try:
            study_id = find_study(db, study).id if study else None
        except StudyError as exc:
            raise typer.BadParameter(exc.message, param_hint="--study") from None
        if what == "dataset":
            from app.services.datasets import export_dataset

            try:
                lines = export_dataset(db, format, out, settings, study_id)
            except StudyError as exc:
                raise typer.BadParameter(exc.message) from None
            typer.echo("\n".join(lines) or "no studies yet")
            return
        text = export_csv(db, what, study_id)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    typer.echo(f"wrote {max(0, text.count(chr(10)) - 1)} rows to {out}")


@admin_cli.command("create")
def admin_create(
    data_dir: Path = typer.Option(None, help=DATA_DIR_HELP),
    username: str = typer.Option(..., help="Login name."),
    password_stdin: bool = typer.Option(
        False, "--password-stdin", help="Read the password from standard input (one line)."
    ),
    password: str = typer.Option(
        None,
        help="Password on the command line (deprecated: other users see it in the process "
        "list and it stays in the shell history; use the prompt or --password-stdin).",
    ),
    admin: bool = typer.Option(
        None,
        "--admin/--no-admin",
        help="Make them an admin (may STOP and release the robot arm without a study on "
        "it) or not; without either an existing experimenter keeps their role.",
    ),
) -> None:
    """Create an experimenter (or set a new password for an existing one, logging out
    every session of theirs).

    The password is asked for (twice, not echoed), or read from standard input with
    ``--password-stdin``.
    """
    import sys

    from app.core.errors import StudyError
    from app.db import session_scope
    from app.services.studies import create_experimenter

    if password_stdin and password is not None:
        raise typer.BadParameter("give either --password-stdin or --password, not both")
    if password_stdin:
        password = sys.stdin.readline().rstrip("\r\n")
    elif password is not None:
        typer.echo(
            "WARNING: --password puts the password in the process list and the shell history; "
            "use the prompt or --password-stdin",
            err=True,
        )
    else:
        password = typer.prompt("Password", hide_input=True, confirmation_prompt=True)

    _, sessions = _sessions(data_dir, must_exist=False)
    try:
        with session_scope(sessions) as db:
            user = create_experimenter(db, username, password, admin=admin)
            role = "admin" if user.is_admin else "experimenter"
    except StudyError as exc:
        raise typer.BadParameter(exc.message) from None
    typer.echo(f"{role} {username!r} ready")

"""Commands of the sim part: ``dualguide clip`` rolls a policy in a task and writes a clip."""

from __future__ import annotations

import os
from pathlib import Path

import typer

from app.cli._app import cli
from sim.catalog import REACHING_SIM, TASK_NAMES


def _parse_size(size: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in size.lower().split("x"))
    except ValueError as exc:
        raise typer.BadParameter(f"--size is WIDTHxHEIGHT, e.g. 320x240; got {size!r}") from exc
    return width, height


@cli.command("clip")
def clip(
    task: str = typer.Option(REACHING_SIM.name, help=" | ".join(TASK_NAMES)),
    steps: int = typer.Option(20, min=1, help="decisions to roll (the clip has steps + 1 frames)"),
    out: Path = typer.Option(Path("clip.mp4"), help="MP4 file to write"),
    seed: int | None = typer.Option(None, help="seed of the episode and of the random policy"),
    size: str = typer.Option("320x240", help="frame size WIDTHxHEIGHT"),
    fps: float | None = typer.Option(None, help="clip fps (default: the task's decision rate)"),
) -> None:
    """Roll a random policy in a simulated task and write an H.264 MP4 clip of it."""
    import time

    from rich.progress import Progress

    import sim
    from sim.clips import encode_mp4, rollout_frames

    try:
        env = sim.make(task, render_size=_parse_size(size))
    except sim.TaskError as exc:
        raise typer.BadParameter(str(exc), param_hint="--task") from exc
    rate = float(fps or env.decision_hz)
    start = time.perf_counter()
    with Progress() as progress:
        bar = progress.add_task(f"{task}: rolling and rendering", total=steps)
        frames = rollout_frames(
            env, steps, seed=seed, progress=lambda n: progress.update(bar, advance=n)
        )
    path = encode_mp4(frames, out, fps=rate)
    took = time.perf_counter() - start
    env.close()
    plays = len(frames) / rate
    typer.echo(
        f"wrote {path} ({len(frames)} frames at {rate:g} fps = {plays:.1f} s of clip) "
        f"in {took:.1f} s ({plays / took:.2f}x real time)"
    )


@cli.command("prepare-clips")
def prepare_clips(
    task: list[str] = typer.Option(
        [REACHING_SIM.name], help="task(s) whose preference clips to draw (repeat the option)"
    ),
    all_tasks: bool = typer.Option(
        False, "--all", help=f"every simulated task ({', '.join(TASK_NAMES)}) instead of --task"
    ),
    jobs: int = typer.Option(
        0, min=0, help="tasks drawn at once, each by its own process (0: one per core)"
    ),
    max_frames: int = typer.Option(
        25, min=1, help="frames per clip (the server's clip_max_frames)"
    ),
    cache_dir: Path | None = typer.Option(
        None, help="pool and clip cache folder (default: ~/.cache/dualguide/preference_pools)"
    ),
) -> None:
    """Draw every candidate preference clip of a task into the machine's clip cache.

    The server does this in the background for its preference studies (niceness 19); run it
    by hand to have the clips ready before the first participant (app.workers.prepare_clips).
    ``scripts/dev.sh serve`` runs it with ``--all`` once per machine, before the server
    starts. Clips already in the cache are not drawn again. The pool is the server's
    (``DUALGUIDE_PREFERENCE_POOL_SIZE``, ``DUALGUIDE_CACHE``).
    """
    import sim
    from app.core.config import Settings
    from app.workers.prepare_clips import prepare_tasks

    settings = Settings()
    tasks = list(TASK_NAMES) if all_tasks else list(dict.fromkeys(task))
    for name in tasks:
        if name not in sim.TASK_NAMES:
            raise typer.BadParameter(
                f"unknown task {name!r}; one of {', '.join(sim.TASK_NAMES)}", param_hint="--task"
            )
    results = prepare_tasks(
        tasks,
        jobs=jobs or (os.cpu_count() or 1),
        max_frames=max_frames,
        cache_dir=cache_dir or settings.cache,
        pool_size=settings.preference_pool_size,
    )
    failed = []
    for name in tasks:
        counts = results[name]
        if "error" in counts:
            failed.append(name)
            typer.echo(f"{name}: drawing its clips failed: {counts['error']}", err=True)
        else:
            typer.echo(f"{name}: {counts['drawn']} drawn, {counts['cached']} already cached")
    if failed:
        raise typer.Exit(1)

"""Draw a task's preference clips into the machine's clip cache before anyone waits for them.

A preference trial asks about fragments of the task's shipped pool; which ones depends on
the answers, but the candidates are a fixed set per method: DRPL's windows (half a fragment
apart), DRPL-SS's scene-graph segments, full_trajectory's trajectories (about a thousand
clips in all on the robot tasks), random_fragment's every window of the fragment length
(2,509 on Reaching-Sim, 1,795 on Placing-Sim; Lunar-Lander's 16,765 are more than
``MOST_ANY_WINDOW``: not drawn ahead, cached as asked). With all of them in the cache
(:mod:`app.workers.clip_cache`), a query's clips are copied instead of drawn, so a person
who answers as soon as the clips play waits only for the learner's update and choice.

    dualguide prepare-clips --task reaching-sim [--task lunar-lander]
    dualguide prepare-clips --all         # every simulated task, one per core at once

The server runs this in the background (niceness 19) for the task of each preference
study as soon as the study exists (``Settings.prepare_clips``), and while it runs no trial
for every other simulated task (``Settings.prepare_clips_ahead``), once per machine: a clip
already cached is not drawn again, and one process draws a task's at a time. How far it got is kept beside the cache (``ready-<task>.json``, every 20
clips and at the end: :func:`read_status`), and a preference study's dashboard shows it;
``dualguide study create`` draws them before it returns. Clips are drawn for the task's
preset fragment settings (Table 5), the server's pool (the shipped one unless
``preference_pool_size``) and its ``clip_max_frames``; a condition that overrides them
gets its clips drawn when asked.
"""

from __future__ import annotations

import argparse
import fcntl
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

#: Most clips of a method whose queries may show any window (``random_fragment``) drawn
#: ahead (about 80 s of a core and 85 MB per 2,500 on this machine).
MOST_ANY_WINDOW = 4000


def candidate_clips(
    task: str,
    method: str,
    max_frames: int,
    cache_dir: Path | None = None,
    config: Any = None,
) -> Iterator[tuple[int, int, list[Any]]]:
    """Every clip ``method`` can ask about on ``task``'s pool: ``(trajectory, index of its
    first moment, its moments)``.

    config: the learner's :class:`~learners.preference.PreferenceConfig` (default: the
    task's preset, i.e. Table 5 and the shipped pool).
    """
    from learners.preference import preset
    from learners.preference.pool import config_pool
    from learners.preference.query_strategies import query_fragments

    config = config or preset(task)
    if cache_dir is not None:
        config = config.with_(cache_dir=str(cache_dir))
    pool = config_pool(task, config, progress=False)
    fragments = query_fragments(method, pool, config)
    seen: set[tuple[int, int, int]] = set()
    for k in range(len(fragments)):
        traj, start, end = fragments.key(k)
        snaps = pool.trajectories[traj].snapshots
        if not snaps:
            continue
        start = max(start, end - max_frames)  # a clip shows the last max_frames moments
        if (traj, start, end) in seen:
            continue
        seen.add((traj, start, end))
        yield traj, start, list(snaps[start:end])


def clips_to_draw(
    task: str,
    methods: tuple[str, ...] | None = None,
    max_frames: int = 25,
    cache_dir: Path | None = None,
    config: Any = None,
) -> list[tuple[int, int, list[Any]]]:
    """The candidate clips of ``methods`` (default: all) that ``prepare`` draws: every one,
    but a method's whose queries may show any window only up to ``MOST_ANY_WINDOW``."""
    from learners.preference.query_strategies import METHODS

    clips: list[tuple[int, int, list[Any]]] = []
    for method in tuple(METHODS) if methods is None else methods:
        found = list(candidate_clips(task, method, max_frames, cache_dir, config))
        if METHODS[method].prepared or len(found) <= MOST_ANY_WINDOW:
            clips += found
    return clips


def prepare(
    task: str,
    methods: tuple[str, ...] | None = None,
    max_frames: int = 25,
    cache_dir: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    config: Any = None,
) -> dict[str, int]:
    """Draw and cache every candidate clip not cached yet; counts of drawn / cached.

    methods: the preference methods whose clips to draw (default: all of them). One whose
    queries may show any window (``random_fragment``: not ``prepared``) is drawn only where
    the pool has at most ``MOST_ANY_WINDOW`` of them (Reaching-Sim's 2,509 and
    Placing-Sim's 1,795 windows, not Lunar-Lander's 16,765: its clips are cached as asked).
    """
    from app.workers.clip_cache import clip_cache_for
    from app.workers.learners import SimClipRenderer

    renderer = SimClipRenderer(task)
    cache = clip_cache_for(renderer, cache_dir)
    if cache is None:
        raise ValueError(f"{task}'s clips are not cacheable")
    clips = clips_to_draw(task, methods, max_frames, cache_dir, config)
    status = status_path(task, cache_dir)
    # One process draws a task's clips at a time (the server's background drawing and a
    # `study create` beside it): the second waits, then finds them cached.
    status.parent.mkdir(parents=True, exist_ok=True)
    with open(status.with_name(f".drawing-{task}.lock"), "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        return draw_clips(renderer, cache, clips, status, progress)


def draw_clips(
    renderer: Any,
    cache: Any,
    clips: list[tuple[int, int, list[Any]]],
    status: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, int]:
    """Draw each of ``clips`` (``(trajectory, first index, moments)``) into ``cache``
    unless it is there; counts of drawn / cached (``prepare``'s loop).

    One trajectory's clips after another, in order: the methods' windows and segments
    overlap (each moment is in about 3.4 clips on Reaching-Sim), and a moment's frame is
    drawn once for all of them (``_TrajectoryFrames``).
    """
    from app.workers.clips import write_clip

    clips = sorted(clips, key=lambda clip: clip[:2])
    frames = _TrajectoryFrames(renderer)
    counts = {"drawn": 0, "cached": 0, "clips": len(clips)}
    with tempfile.TemporaryDirectory(prefix="dg-clips-") as tmp:
        for n, (traj, start, moments) in enumerate(clips):
            if cache.has(moments):
                counts["cached"] += 1
            else:
                path = Path(tmp) / "clip.mp4"
                write_clip(frames.of(traj, start, moments), path, renderer.fps)
                cache.store(moments, path)
                counts["drawn"] += 1
            if progress is not None:
                progress(n + 1, len(clips))
            if status is not None and n % 20 == 0:
                _write_status(status, n + 1, len(clips))
    if status is not None:
        _write_status(status, len(clips), len(clips))
    return counts


class _TrajectoryFrames:
    """The frames of one trajectory's moments, each drawn once while its clips are drawn.

    Keyed by the moment's index in its trajectory; the clips come in the order of their
    first moment, so a frame before the clip asked for is not needed again: at most one
    clip's span of frames is kept (25 frames of 230 KB), not a trajectory's or the pool's.
    """

    def __init__(self, renderer: Any) -> None:
        self.renderer = renderer
        self.trajectory: int | None = None
        self.kept: dict[int, Any] = {}

    def of(self, traj: int, start: int, moments: list[Any]) -> list[Any]:
        """The frames of ``moments``, the moments ``start, start + 1, ...`` of ``traj``
        (asked in the order of ``start``: the frames before it are let go)."""
        if traj != self.trajectory:
            self.trajectory, self.kept = traj, {}
        for index in [i for i in self.kept if i < start]:
            del self.kept[index]
        todo = [i for i in range(len(moments)) if start + i not in self.kept]
        if todo:
            drawn = self.renderer.frames([moments[i] for i in todo])
            for i, frame in zip(todo, drawn, strict=True):
                self.kept[start + i] = frame
        return [self.kept[start + i] for i in range(len(moments))]


def prepare_tasks(
    tasks: list[str],
    jobs: int = 1,
    max_frames: int = 25,
    cache_dir: Path | None = None,
    pool_size: int = 0,
    show: bool = True,
    configs: dict[str, Any] | None = None,
) -> dict[str, dict[str, Any]]:
    """``prepare`` for each of ``tasks`` with the server's pool, ``jobs`` tasks at once (each
    in a process of its own, so each its own renderer and core), with a progress bar per task.

    configs: a task's preference config instead of the server's (``server_config``).
    Returns each task's counts (``prepare``'s), or ``{"error": message}`` for a task whose
    drawing failed (the others are still drawn).
    """
    import multiprocessing
    import queue as queues
    from concurrent.futures import ProcessPoolExecutor

    from rich.progress import Progress

    jobs = max(1, min(int(jobs), len(tasks)))
    context = multiprocessing.get_context("spawn")  # (a renderer's GL state never forked)
    messages = context.Queue()
    results: dict[str, dict[str, Any]] = {}
    with (
        Progress(disable=not show) as progress,
        ProcessPoolExecutor(
            jobs, mp_context=context, initializer=_set_messages, initargs=(messages,)
        ) as pool,
    ):
        bars = {t: progress.add_task(f"{t}: preference clips", total=None) for t in tasks}
        futures = {
            pool.submit(
                _prepare_one,
                t,
                max_frames,
                cache_dir,
                pool_size,
                (configs or {}).get(t),
            ): t
            for t in tasks
        }
        while any(not f.done() for f in futures) or not messages.empty():
            try:
                task, done, total = messages.get(timeout=0.2)
            except queues.Empty:
                continue
            progress.update(bars[task], completed=done, total=total)
        for future, task in futures.items():
            try:
                results[task] = future.result()
            except Exception as exc:  # noqa: BLE001 (reported per task; the others are drawn)
                results[task] = {"error": f"{type(exc).__name__}: {exc}"}
    return results


_messages: Any = None


def _set_messages(messages: Any) -> None:
    global _messages
    _messages = messages


def _prepare_one(
    task: str, max_frames: int, cache_dir: Path | None, pool_size: int, config: Any
) -> dict:
    """One task of ``prepare_tasks``, in its worker process (progress every 10 clips)."""

    def report(done: int, total: int) -> None:
        if _messages is not None and (done % 10 == 0 or done == total):
            _messages.put((task, done, total))

    return prepare(
        task,
        max_frames=max_frames,
        cache_dir=cache_dir,
        progress=report,
        config=config or server_config(task, pool_size, cache_dir),
    )


def status_path(task: str, cache_dir: Path | None) -> Path:
    """Where ``prepare`` keeps how far it got for ``task`` (beside the clip cache)."""
    from app.workers.clip_cache import clip_folder

    return clip_folder(cache_dir) / f"ready-{task}.json"


def _write_status(path: Path, done: int, total: int) -> None:
    import json
    import time

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps({"done": done, "total": total, "at": time.time()}))
        os.replace(tmp, path)
    except OSError:  # a read-only cache: the dashboard then says nothing is known
        pass


def read_status(task: str, cache_dir: Path | None) -> dict[str, Any] | None:
    """``{"done", "total", "percent", "at"}``: the candidate clips of ``task`` in the
    machine's cache, as the last ``prepare`` left them; None if it never ran here."""
    import json

    try:
        data = json.loads(status_path(task, cache_dir).read_text())
        done, total = int(data["done"]), int(data["total"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    percent = 100 if total <= 0 else min(100, int(100 * done / total))
    return {"done": done, "total": total, "percent": percent, "at": float(data.get("at", 0))}


def server_config(task: str, pool_size: int, cache_dir: Path | None) -> Any:
    """The preference config whose pool the server's trials of ``task`` use (its
    ``preference_pool_size`` and cache: ``app.guidance.preference.pool_changes``)."""
    from app.guidance.preference import pool_changes
    from learners.preference import preset

    return preset(task).with_(**pool_changes(pool_size, cache_dir))


def prepare_in_background(tasks: list[str], settings: Any) -> Any:
    """Start ``prepare`` for ``tasks`` in a niceness-19 subprocess (returns it, or None)."""
    tasks = [t for t in dict.fromkeys(tasks) if t]
    if not tasks:
        return None
    logs = Path(settings.data_dir) / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "app.workers.prepare_clips", "--max-frames"]
    cmd += [
        str(settings.clip_max_frames),
        *(["--cache-dir", str(settings.cache)] * bool(settings.cache)),
        *(
            ["--pool-size", str(settings.preference_pool_size)]
            * bool(settings.preference_pool_size)
        ),
    ]
    cmd += tasks
    return niced_process(cmd, logs / "prepare-clips.log")


def niced_process(cmd: list[str], log_path: Path) -> Any:
    """``cmd`` started at niceness 19, its output appended to ``log_path`` (the server's
    background work: these clips, the first queries of ``app.workers.first_query``)."""
    import subprocess

    with open(log_path, "ab") as log:  # (the child keeps its own copy)
        return subprocess.Popen(
            cmd,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            preexec_fn=lambda: os.nice(19),  # noqa: PLW1509 (no threads in the child yet)
            env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")},
        )


def main(argv: list[str] | None = None) -> int:
    """The server's background drawing: each task in turn (one that fails is reported and
    the next drawn); SIGTERM stops it cleanly (its scratch folder removed)."""
    import signal
    import traceback

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tasks", nargs="+")
    parser.add_argument("--max-frames", type=int, default=25)
    parser.add_argument("--cache-dir", type=Path, default=None)
    parser.add_argument("--pool-size", type=int, default=0, help="0: the preset's pool")
    args = parser.parse_args(argv)
    failed = 0
    for task in args.tasks:
        try:
            counts = prepare(
                task,
                max_frames=args.max_frames,
                cache_dir=args.cache_dir,
                config=server_config(task, args.pool_size, args.cache_dir),
            )
        except Exception:  # noqa: BLE001 (reported; the other tasks are still drawn)
            failed += 1
            print(f"{task}: drawing its clips failed", flush=True)
            traceback.print_exc()
            continue
        print(f"{task}: {counts}", flush=True)
    return 1 if failed else 0


def iter_tasks(studies: Iterator[Any]) -> list[str]:
    """The simulated tasks of studies whose guidance type keeps its clips by content
    (``caches_clips``: preference, whose pool clips every trial shows; real arms' clips
    come from a camera)."""
    from app import guidance
    from sim.catalog import ALL_TASKS

    out = []
    for study in studies:
        entry = ALL_TASKS.get(study.task)
        caches = study.guidance in guidance.TYPES and guidance.get(study.guidance).caches_clips
        if caches and entry is not None and not entry.real:
            out.append(study.task)
    return out


if __name__ == "__main__":
    raise SystemExit(main())

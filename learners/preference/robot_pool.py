"""The trajectory pool of a real task, collected on the robot once, with camera clips.

The appendix's preference studies on the physical arm show the participant clips of
trajectories the arm has already done: the pool is collected on the robot once, before the
study, and every trial draws its queries from it. The arm does not move during a
preference trial, so such a trial never holds the robot (``app.workers.supervisor``).

Collection (``dualguide robot-pool --task reaching-real``) runs the twin's policy mix
(:data:`learners.preference.pool.POLICY_MIX`: random, goal-biased and scripted episodes,
the goal seeker scaled to the real arm's per-axis step) through the real task's safety
layer, and stores each step's state, action, scene graph and camera frame (the real
task's ``snapshot()``; clips are made from these frames, never from a second connection to
the robot). Each episode draws from its own seeded stream, and the pool is saved after
every episode (``<pool>.partial.pkl``), so an interrupted collection (a robot error, an
e-stop, Ctrl+C) goes on where it stopped when the same command is run again.

Where it lives: ``<cache>/robot/<robot name>/<task>_v<POOL_VERSION>.pkl``, with ``<cache>``
the server's pool cache (``Settings.cache``, default ``~/.cache/dualguide/
preference_pools``) and the robot's name from its calibration file, so two arms never
share a pool. A trial uses the whole collected pool: ``preference_pool_size`` (a setting
for the simulated tasks' demos) does not apply.
"""

from __future__ import annotations

import datetime as dt
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from learners.preference.features import feature_spec
from learners.preference.pool import (
    POOL_VERSION,
    CollectionPolicy,
    collect_episode,
    policy_schedule,
    pool_meta,
    trajectory_of,
)
from learners.preference.trajectory import TrajectoryPool

Progress = Callable[[int, int], None]


class RobotPoolMissing(ValueError):
    """A real task has no usable pool on this robot (with what to run to collect one)."""


def collect_command(task: str) -> str:
    """The command that collects a real task's pool (named in every error)."""
    return f"dualguide robot-pool --task {task}"


def robot_name(robot: str | None = None) -> str:
    """The configured robot's name (its calibration's ``name``), or ``robot`` if given."""
    if robot:
        return robot
    from sim.real import configured_calibration

    calibration = configured_calibration()
    if calibration is None:
        raise RobotPoolMissing(
            "no robot is configured (DUALGUIDE_ROBOT names the arm's calibration file), so "
            "there is no pool collected on one"
        )
    return calibration.name


def robot_pool_path(task: str, robot: str, cache_dir: Path | str | None = None) -> Path:
    """Where the pool of ``task`` collected on ``robot`` is kept."""
    from learners.preference.config import default_cache_dir

    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", robot) or "arm"
    root = Path(cache_dir) if cache_dir else default_cache_dir()
    return root / "robot" / safe / f"{task}_v{POOL_VERSION}.pkl"


def partial_path(path: Path) -> Path:
    """The file an unfinished collection is saved to after each episode."""
    return path.with_name(path.stem + ".partial.pkl")


def load_robot_pool(
    task: str, robot: str | None = None, cache_dir: Path | str | None = None
) -> TrajectoryPool:
    """The pool of ``task`` collected on the robot (default: the configured one).

    Raises RobotPoolMissing (saying what to run) when there is none, when only an
    unfinished collection is there, or when it was collected by another pool version.
    """
    name = robot_name(robot)
    path = robot_pool_path(task, name, cache_dir)
    if not path.exists():
        unfinished = partial_path(path)
        state = (
            f"only an unfinished collection is there ({unfinished.name}); "
            if unfinished.exists()
            else ""
        )
        raise RobotPoolMissing(
            f"no pool of {task} has been collected on the robot {name!r} ({path}): "
            f"{state}run `{collect_command(task)}` with the arm connected"
        )
    pool = TrajectoryPool.load(path)
    version = pool.meta.get("version")
    if version != POOL_VERSION or pool.task != task:
        raise RobotPoolMissing(
            f"{path} holds a pool of {pool.task} (version {version}), not of {task} "
            f"(version {POOL_VERSION}): collect it again with `{collect_command(task)} --replace`"
        )
    if pool.feature_names != list(feature_spec(task).names):
        raise RobotPoolMissing(
            f"{path} was collected with other reward features; collect it again with "
            f"`{collect_command(task)} --replace`"
        )
    return pool


def robot_pool_ready(task: str, robot: str, cache_dir: Path | str | None = None) -> str | None:
    """None when ``task`` has a usable pool on ``robot``; otherwise why not (a sentence)."""
    try:
        load_robot_pool(task, robot, cache_dir)
    except RobotPoolMissing as exc:
        return str(exc)
    return None


def collect_robot_pool(
    task: str,
    env: Any,
    n: int,
    robot: str,
    seed: int = 0,
    horizon: int | None = None,
    cache_dir: Path | str | None = None,
    replace: bool = False,
    progress: Progress | None = None,
) -> TrajectoryPool:
    """Collect (or go on collecting) n trajectories of ``task`` on the connected ``env``.

    env: the real task's environment (``sim.real.make_real_task``), connected, with a
    camera; its ``max_episode_steps`` should be the horizon. The pool is saved after each
    episode and, once complete, where :func:`load_robot_pool` finds it. An existing
    complete pool is kept unless ``replace``; an unfinished one of the same (n, seed,
    horizon) is resumed, one of other settings refused.
    """
    from learners.preference.config import preset

    horizon = horizon or preset(task).pool_horizon
    path = robot_pool_path(task, robot, cache_dir)
    partial = partial_path(path)
    if path.exists() and not replace:
        raise FileExistsError(
            f"{path} holds the pool of {task} on {robot!r} already; pass --replace to "
            "collect it again"
        )
    meta = {
        **pool_meta(task, seed, horizon),
        "n": n,
        "robot": robot,
        "camera": bool(getattr(env, "camera", None) is not None),
    }
    names = list(env.scene_graph_names)
    trajectories = []
    if partial.exists():
        done = TrajectoryPool.load(partial)
        same = {k: done.meta.get(k) for k in ("n", "seed", "horizon", "version")}
        wanted = {k: meta[k] for k in ("n", "seed", "horizon", "version")}
        if same != wanted or done.task != task:
            raise ValueError(
                f"{partial} is an unfinished collection with other settings ({same}); "
                f"delete it, or collect with those settings to finish it"
            )
        trajectories = list(done.trajectories)
    schedule = policy_schedule(task, n)
    spec_names = list(feature_spec(task).names)
    if progress is not None:
        progress(len(trajectories), n)
    for i in range(len(trajectories), n):
        rng = np.random.default_rng([seed, i])  # per episode, so a resumed run draws the same
        episode = collect_episode(
            env, CollectionPolicy(task, schedule[i]), seed * 100_000 + i, horizon, rng
        )
        trajectories.append(trajectory_of(task, episode, names, schedule[i]))
        TrajectoryPool(task, trajectories, spec_names, names, meta).save(partial)
        if progress is not None:
            progress(i + 1, n)
    meta["collected_at"] = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    pool = TrajectoryPool(task, trajectories, spec_names, names, meta)
    pool.save(path)
    partial.unlink(missing_ok=True)
    return pool


__all__ = [
    "RobotPoolMissing",
    "collect_robot_pool",
    "load_robot_pool",
    "robot_name",
    "robot_pool_path",
    "robot_pool_ready",
]

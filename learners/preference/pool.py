"""Collecting the trajectory pool: 120 full trajectories per task (Table 5).

The pool must cover the scene-graph states, or no query can tell the teacher's weights on
a predicate apart. It mixes collection policies (fractions: each task profile's
``pool_mix``, :data:`POLICY_MIX`):

- ``random``: uniform actions;
- ``biased``: uniform actions plus a drift toward the task's goal (the pad / the target
  area / above the hoop), so that episodes wander into the goal region at varied times;
- ``scripted``: a goal-seeking controller with Gaussian action noise (sigma 0.3) that
  first visits one or two random waypoints of the workspace (Lunar-Lander: gymnasium's
  ``heuristic`` lander), so the pool also holds long episodes on every side of the
  scene graph's lines that still end at the goal.

Pools keep every step's environment snapshot, so that any fragment can be rendered later
as a clip. The pools of the presets are shipped with the package (``pools/``, see
:mod:`learners.preference.shipped`); others are cached as pickles in
``config.cache_dir``. A cached pool is reused while its feature names match. After a
change to the sim tasks or to the collection, bump :data:`POOL_VERSION` (or delete the
cache) so pools are collected again, and ship the presets' pools afresh
(``dualguide preference-pool --task T --ship``, then rerun the preference results).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from learners.preference.features import feature_spec, sim_twin
from learners.preference.goals import GoalSeeker
from learners.preference.trajectory import Trajectory, TrajectoryPool
from learners.profiles import SIM_PROFILES
from sim import catalog
from sim.catalog import REAL_TASK_NAMES

log = logging.getLogger(__name__)
# 2: robot snapshots carry the gripper command (sim 28def0d); v1 pools cannot be restored
POOL_VERSION = 2

# task -> policy name -> fraction of the pool's episodes (each profile's ``pool_mix``)
POLICY_MIX: dict[str, dict[str, float]] = {p.name: dict(p.pool_mix) for p in SIM_PROFILES.values()}


def make_env(task: str, **kwargs: Any):
    """The task's environment, ``sim.make(task, **kwargs)``."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import sim

    return sim.make(task, **kwargs)


class CollectionPolicy:
    """One of the pool's collection policies (``random``, ``biased``, ``scripted``).

    task: the task name; kind: the policy name.
    """

    def __init__(self, task: str, kind: str) -> None:
        if kind not in POLICY_KINDS:
            raise ValueError(f"unknown collection policy {kind!r}; known: {POLICY_KINDS}")
        self.task, self.kind = sim_twin(task), kind  # a real task collects like its twin
        self.gripper = catalog.task(self.task).gripper
        self.seeker: GoalSeeker | None = None

    def reset(self, env: Any, rng: np.random.Generator) -> None:
        """Start an episode (the scripted policy draws its waypoint here)."""
        if self.kind != "random":
            self.seeker = GoalSeeker(self.task, env, rng, waypoint=self.kind == "scripted")

    def __call__(self, env: Any, obs: np.ndarray, t: int, rng: np.random.Generator):
        shape = env.action_space.shape
        if self.kind == "random":
            a = rng.uniform(-1, 1, shape)
        elif self.kind == "biased":
            a = np.clip(0.6 * self.seeker(obs) + rng.uniform(-1, 1, shape), -1, 1)
        else:
            return np.clip(self.seeker(obs) + rng.normal(0, 0.3, shape), -1, 1)
        if self.gripper:
            # Opening the gripper ends a Placing episode: random kinds hold the ball and
            # drop it with probability RANDOM_RELEASE per step, so they wander first.
            a[3] = -1.0 if rng.random() < RANDOM_RELEASE else 1.0
        return a


POLICY_KINDS = ("random", "biased", "scripted")
RANDOM_RELEASE = 0.04


def policy_schedule(task: str, n: int) -> list[str]:
    """Which policy collects each of the n episodes (the mix, rounded, interleaved)."""
    mix = POLICY_MIX[sim_twin(task)]
    names = list(mix)
    counts = np.floor(np.array([mix[k] for k in names]) * n).astype(int)
    counts[-1] += n - counts.sum()
    sched = [k for k, c in zip(names, counts, strict=True) for _ in range(c)]
    # A fixed shuffle, so that a small pool (the first episodes) still mixes policies.
    return [sched[i] for i in np.random.default_rng(12345).permutation(n)]


def collect_episode(
    env: Any, policy: CollectionPolicy, seed: int, horizon: int, rng: np.random.Generator
) -> dict[str, Any]:
    """Roll out one episode and record each step's state, action, scene graph, snapshot.

    An episode that terminates (the reaching target entered, the lander at rest or
    crashed, the ball dropped) gets its final state as one more step with a zero action:
    otherwise the moment that earns the task's reward would be in no recorded step.
    """
    obs, _ = env.reset(seed=seed)
    policy.reset(env, rng)
    low, high = env.action_space.low, env.action_space.high
    rec: dict[str, list] = {k: [] for k in ("s", "a", "g", "snap", "r")}
    success = False
    term = False
    for t in range(horizon):
        snap = env.snapshot()
        a = np.clip(np.asarray(policy(env, obs, t, rng), dtype=np.float64), low, high)
        g = np.asarray(env.scene_graph(obs, a), dtype=bool)
        next_obs, r, term, trunc, info = env.step(a)
        rec["s"].append(np.asarray(obs, dtype=np.float64))
        rec["a"].append(a)
        rec["g"].append(g)
        rec["snap"].append(snap)
        rec["r"].append(float(r))
        success = success or bool(info.get("is_success", False))
        obs = next_obs
        if term or trunc:
            break
    if term:
        zero = np.zeros(env.action_space.shape)
        rec["s"].append(np.asarray(obs, dtype=np.float64))
        rec["a"].append(zero)
        rec["g"].append(np.asarray(env.scene_graph(obs, zero), dtype=bool))
        rec["snap"].append(env.snapshot())
        rec["r"].append(0.0)
    return {**{k: v for k, v in rec.items()}, "success": success}


def trajectory_of(task: str, episode: dict[str, Any], names: list[str], policy: str) -> Trajectory:
    """A recorded episode (:func:`collect_episode`) as a pool trajectory, with its phi."""
    states, actions = np.array(episode["s"]), np.array(episode["a"])
    g = np.array(episode["g"], dtype=bool)
    return Trajectory(
        states=states,
        actions=actions,
        abstract_states=g,
        phi=feature_spec(task).phi(g, states, actions, names),
        snapshots=episode["snap"],
        env_rewards=np.array(episode["r"]),
        success=episode["success"],
        policy=policy,
    )


def pool_meta(task: str, seed: int, horizon: int) -> dict[str, Any]:
    """How a pool was collected (kept in the pool)."""
    return {
        "seed": seed,
        "horizon": horizon,
        "mix": POLICY_MIX[sim_twin(task)],
        "version": POOL_VERSION,
    }


def collect_pool(
    task: str, n: int, seed: int, horizon: int, progress: bool = True
) -> TrajectoryPool:
    """Collect n full trajectories of ``task`` with the documented policy mix."""
    spec = feature_spec(task)
    env = make_env(task, max_episode_steps=horizon)
    names = list(env.scene_graph_names)
    rng = np.random.default_rng(seed)
    trajectories = []
    schedule = policy_schedule(task, n)
    for i, name in enumerate(tqdm(schedule, desc=f"pool {task}", disable=not progress)):
        ep = collect_episode(env, CollectionPolicy(task, name), seed * 100_000 + i, horizon, rng)
        trajectories.append(trajectory_of(task, ep, names, name))
    env.close()
    return TrajectoryPool(
        task, trajectories, list(spec.names), names, pool_meta(task, seed, horizon)
    )


def pool_path(task: str, n: int, seed: int, horizon: int, cache_dir: Path) -> Path:
    """The cache file of a pool."""
    return Path(cache_dir) / f"{task}_n{n}_h{horizon}_seed{seed}_v{POOL_VERSION}.pkl"


def load_or_collect_pool(
    task: str,
    n: int = 120,
    seed: int = 0,
    cache_dir: Path | str | None = None,
    horizon: int | None = None,
    progress: bool = True,
    shipped: bool = True,
) -> TrajectoryPool:
    """The pool of (task, n, seed, horizon): the shipped one if there is one, else cached.

    The pools RESULTS.md and the study use are shipped with the package
    (:mod:`learners.preference.shipped`): the same trajectories on every machine, with
    no collection. Any other (task, n, seed, horizon), or ``shipped=False``, is collected
    on first use and cached in ``cache_dir``. A shipped pool that fails its checksum or
    has stale feature names raises :class:`~learners.preference.shipped.ShippedPoolError`
    rather than being collected again quietly, which would change the results.

    A real task's pool is not here: it is collected on the robot
    (:func:`learners.preference.robot_pool.load_robot_pool`; :func:`config_pool` and the
    learner load it).
    """
    from learners.preference.config import default_cache_dir, preset
    from learners.preference.shipped import load_shipped, pool_name, shipped_entry

    if task in REAL_TASK_NAMES:  # never collected here: a person collects it at the robot
        raise ValueError(
            f"{task}'s pool is collected on the robot (`dualguide robot-pool --task {task}`) "
            "and loaded with learners.preference.robot_pool.load_robot_pool"
        )
    horizon = horizon or preset(task).pool_horizon
    names = list(feature_spec(task).names)
    name = pool_name(task, n, seed, horizon, POOL_VERSION)
    if shipped and shipped_entry(name) is not None:
        return load_shipped(name, names)
    path = pool_path(task, n, seed, horizon, Path(cache_dir or default_cache_dir()))
    if path.exists():
        pool = TrajectoryPool.load(path)
        if pool.feature_names == names:
            return pool
        log.warning("pool %s has stale features; collecting it again", path)
    pool = collect_pool(task, n, seed, horizon, progress=progress)
    pool.save(path)
    return pool


def ship_pool(task: str, n: int, seed: int, horizon: int, progress: bool = True) -> dict:
    """Collect the pool of (task, n, seed, horizon) afresh and ship it (its manifest entry)."""
    from learners.preference.shipped import pool_name, ship

    pool = collect_pool(task, n, seed, horizon, progress=progress)
    return ship(pool, pool_name(task, n, seed, horizon, POOL_VERSION))


def config_pool(task: str, config: Any, progress: bool = True) -> TrajectoryPool:
    """The cached pool a :class:`~learners.preference.config.PreferenceConfig` names."""
    return load_or_collect_pool(
        task,
        n=config.pool_size,
        seed=config.pool_seed,
        cache_dir=config.resolved_cache_dir(),
        horizon=config.pool_horizon,
        progress=progress,
    )

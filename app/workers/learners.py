"""The real trial learners' factory: each guidance type builds its own (``app.guidance``).

A worker loads this module as its learner factory (``build`` and ``renderer``); tests
may name another module with the same two functions (``DUALGUIDE_LEARNER_FACTORY``).

Checkpoints: both learners resume exactly from their saved state (and if a checkpoint
cannot be loaded, the trial is replayed from its seed with the recorded answers). A trial
saves one after every answered query, in ``<data_dir>/checkpoints/<trial_id>/``. A
restarted worker loads it and continues numbering queries from the learner's own count,
so the query it asks next is the unanswered one (the web teacher reuses its stored row),
and an answered query is never asked again. What each type's learner is and how its
budget and parameters reach it: :mod:`app.guidance.evaluative`,
:mod:`app.guidance.preference`.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from app import guidance
from app.contracts.spec import CatchClip, TrialLearner, TrialSpec
from learners.teacher import Teacher

os.environ.setdefault("MUJOCO_GL", "egl")


class SimClipRenderer:
    """Renders environment snapshots with one reused off-screen renderer of the task."""

    def __init__(self, task: str) -> None:
        import sim

        self.env = sim.make(task)
        self.env.reset(seed=0)
        self.fps = float(self.env.decision_hz)
        # frames worth drawing in a thread beside the learner (RenderAhead.draw_soon)
        self.draws_beside = bool(getattr(self.env.unwrapped, "renders_beside_python", False))
        # a simulated scene looks the same from the same snapshots: its clips are cached
        # by content (app.workers.clip_cache)
        self.clip_cache_salt = clip_cache_salt(task)

    def frames(self, snapshots: list[Any]) -> list[np.ndarray]:
        """One frame per snapshot (restores each, then renders)."""
        try:
            from sim.clips import render_snapshots
        except ImportError:
            render_snapshots = None
        if render_snapshots is not None:
            return list(render_snapshots(self.env, snapshots))
        out = []
        for snap in snapshots:
            self.env.restore(snap)
            out.append(np.asarray(self.env.render()))
        return out


def build(spec: TrialSpec, teacher: Teacher) -> TrialLearner:
    """The learner of a trial, built by its guidance type (resumed from its checkpoint)."""
    return guidance.get(spec.guidance).build_trial(spec, teacher)


class RealClipRenderer:
    """Clips of a real task: the camera frames its snapshots carry.

    The worker never opens a second connection to the robot to draw anything; what the
    participant sees is what the camera saw at each step.
    """

    def __init__(self, task: str, size: tuple[int, int] = (320, 240)) -> None:
        self.size = size
        self.fps = 5.0  # the real tasks' decision rate

    def frames(self, snapshots: list[Any]) -> list[np.ndarray]:
        from sim.real.tasks import frames_of_snapshots

        return frames_of_snapshots(list(snapshots), self.size)


def clip_cache_salt(task: str) -> str | None:
    """What besides the moments decides a task's clip (None: a camera's, never cached).

    Known without building the renderer, so a trial whose clips are all cached never builds
    one (its EGL context and first frames cost about 2 s). The scene, camera and frame rate
    are the task's code: a change there bumps ``app.workers.clip_cache.VERSION``.
    """
    import sim
    from sim.catalog import ALL_TASKS

    if task not in ALL_TASKS or ALL_TASKS[task].real:
        return None
    width, height = sim.DEFAULT_RENDER_SIZE
    return f"sim|{task}|{width}x{height}"


def renderer(spec: TrialSpec) -> SimClipRenderer | RealClipRenderer:
    """The clip renderer of the trial's task."""
    from sim.catalog import ALL_TASKS

    if spec.task in ALL_TASKS and ALL_TASKS[spec.task].real:
        return RealClipRenderer(spec.task)
    return SimClipRenderer(spec.task)


class SimCatchSource:
    """Catch material from a trial's task (:class:`app.contracts.spec.CatchSource`).

    Evaluative: a rollout of the task's scripted controller (the preference pool's goal
    seeker, ``learners.preference.goals.GoalSeeker``, without waypoints) toward its goal,
    or with its actions reversed (away from the goal; Placing: the gripper opens, the ball
    drops), from a seeded reset; the clip's abstract state is the task's scene graph at its
    last step, as a learner's query carries. Preference: of up to 60 of the fragments the
    trial's learner compares (``query_fragments``: DRPL's windows, DRPL-SS's segments...),
    drawn at random, the best and the worst under the task's true reward weights
    (``true_theta``), so a catch clip is as long as the learner's own.
    """

    def __init__(self, spec: TrialSpec, trial_learner: Any) -> None:
        self.spec = spec
        self.trial_learner = trial_learner
        self._env: Any = None
        self._fragments: Any = None

    #: a rollout shorter than this (a start next to the goal) is drawn again, up to 5 times
    MIN_STEPS = 10
    MAX_STEPS = 400
    #: fragments drawn for a preference catch pair (its best and worst are shown)
    PAIR_DRAW = 60

    def scripted_clip(self, success: bool, rng: np.random.Generator) -> CatchClip:
        """One scripted rollout (the clip keeps its last steps) and its last abstract state.

        Failure reverses the controller's motion but keeps its gripper command (Placing:
        the ball is carried away from the hoop rather than dropped at once, which would
        end the clip after one step).
        """
        import sim
        from sim.catalog import ALL_TASKS

        entry = ALL_TASKS.get(self.spec.task)
        if entry is not None and entry.real:  # refused at study creation too
            raise RuntimeError(
                f"no scripted catch clips on {self.spec.task}: the rollout would move the arm"
            )
        if self._env is None:
            self._env = sim.make(self.spec.task)
        clip = CatchClip([], np.zeros(0, dtype=bool))
        for _ in range(5):
            clip = self._rollout(success, rng)
            if len(clip.snapshots) >= self.MIN_STEPS:
                break
        return clip

    def _rollout(self, success: bool, rng: np.random.Generator) -> CatchClip:
        from learners.preference.goals import GoalSeeker
        from sim.catalog import task

        env = self._env
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        seeker = GoalSeeker(self.spec.task, env, rng, waypoint=False)
        snapshots = []
        for _ in range(self.MAX_STEPS):
            snapshots.append(env.snapshot())
            action = np.asarray(seeker(obs), dtype=float)
            if not success:
                motion = -action
                if task(self.spec.task).gripper:  # away from the goal, the gripper as set
                    motion[3:] = action[3:]
                action = motion
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        snapshots.append(env.snapshot())
        # g = scene_graph(s_{t+1}, a_t) of the last step, as FeedbackEnv computes a query's
        return CatchClip(snapshots, np.asarray(env.scene_graph(obs, action), dtype=bool))

    def clear_pair(self, rng: np.random.Generator) -> tuple[Any, Any]:
        """(the better, the worse) of a random draw of the learner's query fragments."""
        from learners.preference import true_theta
        from learners.preference.query_strategies import query_fragments

        learner = self.trial_learner.learner
        pool = learner.pool
        if self._fragments is None:
            self._fragments = query_fragments(learner.method, pool, learner.config)
        theta = np.asarray(true_theta(self.spec.task), dtype=float)
        for fragments in (self._fragments, pool.full_trajectories()):
            picks = rng.choice(
                len(fragments), size=min(self.PAIR_DRAW, len(fragments)), replace=False
            )
            rewards = fragments.features[picks] @ theta
            if rewards.max() > rewards.min():  # (else the whole trajectories: they differ)
                break
        best, worst = int(picks[np.argmax(rewards)]), int(picks[np.argmin(rewards)])
        return (
            pool.segment(*fragments.key(best), catch=True),
            pool.segment(*fragments.key(worst), catch=True),
        )


def catch_source(spec: TrialSpec, trial_learner: Any) -> SimCatchSource:
    """The catch material of a real trial."""
    return SimCatchSource(spec, trial_learner)

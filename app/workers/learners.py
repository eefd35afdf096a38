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
from app.workers.spec import TrialLearner, TrialSpec
from learners.teacher import Teacher

os.environ.setdefault("MUJOCO_GL", "egl")


class SimClipRenderer:
    """Renders environment snapshots with one reused off-screen renderer of the task."""

    def __init__(self, task: str) -> None:
        import sim

        self.env = sim.make(task)
        self.env.reset(seed=0)
        self.fps = float(self.env.decision_hz)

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


def renderer(spec: TrialSpec) -> SimClipRenderer | RealClipRenderer:
    """The clip renderer of the trial's task."""
    from sim.catalog import ALL_TASKS

    if spec.task in ALL_TASKS and ALL_TASKS[spec.task].real:
        return RealClipRenderer(spec.task)
    return SimClipRenderer(spec.task)

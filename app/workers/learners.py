"""The real trial learners: ``learners.evaluative`` (EF, DREF) and ``learners.preference``.

A worker loads this module as its learner factory (``build`` and ``renderer``); tests
may name another module with the same two functions (``DUALGUIDE_LEARNER_FACTORY``).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from app.workers.spec import Progress, TrialResult, TrialSpec
from learners.teacher import Teacher

os.environ.setdefault("MUJOCO_GL", "egl")


class SimClipRenderer:
    """Renders environment snapshots with one reused off-screen renderer of the task."""

    def __init__(self, task: str) -> None:
        import sim

        self.env = sim.make(task)
        self.fps = float(self.env.decision_hz)

    def frames(self, snapshots: list[Any]) -> list[np.ndarray]:
        """One frame per snapshot (restores each, then renders)."""
        from sim.clips import render_snapshots

        return list(render_snapshots(self.env, snapshots))


class EvaluativeTrial:
    """An EF / DREF learner trained for ``budget`` environment steps."""

    def __init__(self, spec: TrialSpec, teacher: Teacher) -> None:
        from learners.evaluative import EvaluativeConfig, build_learner

        self.spec = spec
        self.learner = build_learner(spec.task, spec.algo, teacher, EvaluativeConfig(), spec.seed)

    def run(self, progress: Progress) -> TrialResult:
        """Train, then evaluate the final policy."""
        self.learner.learn(self.spec.budget, progress=progress)
        self.learner.save(self.spec.checkpoint_dir / "final")
        mean_return, success = (None, None)
        if self.spec.eval_episodes > 0:
            mean_return, success = self.learner.evaluate_policy(self.spec.eval_episodes)
        return TrialResult(
            final_return=_float(mean_return),
            final_success=_float(success),
            extra={"stats": self.learner.stats()},
        )


class PreferenceTrial:
    """A DRPL / random_fragment / DRPL-SS learner asking ``budget`` queries."""

    def __init__(self, spec: TrialSpec, teacher: Teacher) -> None:
        from learners.preference import PreferenceConfig, PreferenceLearner

        self.spec = spec
        config = PreferenceConfig(n_queries=spec.budget)
        self.learner = PreferenceLearner(spec.task, spec.algo, teacher, config, spec.seed)

    def run(self, progress: Progress) -> TrialResult:
        """Ask the queries, then report the learned reward weights."""
        self.learner.run(progress=progress)
        theta = np.asarray(self.learner.estimate(), dtype=float)
        return TrialResult(theta=theta.tolist(), feature_names=list(self.learner.feature_names))


def build(spec: TrialSpec, teacher: Teacher) -> EvaluativeTrial | PreferenceTrial:
    """The learner of a trial, by guidance type."""
    if spec.guidance == "evaluative":
        return EvaluativeTrial(spec, teacher)
    return PreferenceTrial(spec, teacher)


def renderer(spec: TrialSpec) -> SimClipRenderer:
    """The clip renderer of the trial's task."""
    return SimClipRenderer(spec.task)


def _float(value: Any) -> float | None:
    return None if value is None else float(value)

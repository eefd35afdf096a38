"""The real trial learners: ``learners.evaluative`` (EF, DREF) and ``learners.preference``.

A worker loads this module as its learner factory (``build`` and ``renderer``); tests
may name another module with the same two functions (``DUALGUIDE_LEARNER_FACTORY``).

Checkpoints: both learners resume exactly from their saved state (and if a checkpoint
cannot be loaded, the trial is replayed from its seed with the recorded answers). A trial saves one
after every answered query (evaluative: after the queried step's transition is stored;
preference: after each answer), in ``<data_dir>/checkpoints/<trial_id>/``. A restarted
worker loads it and continues numbering queries from the learner's own count, so the
query it asks next is the unanswered one (the web teacher reuses its stored row), and
an answered query is never asked again.

Study budgets: an evaluative trial trains ``budget`` steps with the task's Table 4
preset, except that the replay buffer is sized to the budget (Table 4's 1e6 would
allocate memory a 1,250-step trial never uses). A preference trial asks ``budget``
queries with the task's Table 5 preset; ``pool_size`` (Table 5: 120) may be lowered by
the server setting ``preference_pool_size`` for quick demos and tests.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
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


def _set_asked(teacher: Teacher, count: int) -> None:
    if hasattr(teacher, "asked"):
        teacher.asked = int(count)


class EvaluativeTrial:
    """An EF / DREF learner trained for ``budget`` environment steps, checkpointed per answer."""

    def __init__(self, spec: TrialSpec, teacher: Teacher) -> None:
        from learners.evaluative import PRESETS, build_learner, load_learner

        self.spec = spec
        self.checkpoint = spec.checkpoint_dir / "evaluative.pt"
        self.learner = None
        if self.checkpoint.exists():
            try:
                self.learner = load_learner(self.checkpoint, teacher)
                _set_asked(teacher, self.learner.stats()["queries"])
            except Exception as exc:  # noqa: BLE001 (any unreadable checkpoint: replay instead)
                _set_aside(self.checkpoint, exc)
        if self.learner is None:
            config = PRESETS[spec.task].replace(
                total_steps=spec.budget, buffer_size=max(spec.budget + 100, 1000)
            )
            self.learner = build_learner(spec.task, spec.algo, teacher, config, spec.seed)

    def run(self, progress: Progress) -> TrialResult:
        """Train to the budget, then evaluate the final policy."""

        def on_step(info: dict[str, Any]) -> None:
            if info.get("queried"):
                self.learner.save(self.checkpoint)
            progress(info)

        self.learner.learn(self.spec.budget, progress=on_step)
        self.learner.save(self.checkpoint)
        mean_return, success = None, None
        if self.spec.eval_episodes > 0:
            mean_return, success = self.learner.evaluate_policy(self.spec.eval_episodes)
        stats = self.learner.stats()
        return TrialResult(
            final_return=_float(mean_return),
            final_success=_float(success),
            extra={"stats": stats},
        )


class PreferenceTrial:
    """A DRPL / random_fragment / DRPL-SS learner asking ``budget`` queries."""

    def __init__(self, spec: TrialSpec, teacher: Teacher) -> None:
        from learners.preference import PreferenceLearner, preset

        self.spec = spec
        self.checkpoint = spec.checkpoint_dir / "preference.json"
        self.learner = None
        if self.checkpoint.exists():
            try:
                state = json.loads(self.checkpoint.read_text())
                self.learner = PreferenceLearner.from_state(state, teacher)
                _set_asked(teacher, len(self.learner.answers))
            except Exception as exc:  # noqa: BLE001 (any unreadable checkpoint: replay instead)
                _set_aside(self.checkpoint, exc)
        if self.learner is None:
            config = preset(spec.task).with_(queries=spec.budget)
            if spec.pool_size:
                config = config.with_(pool_size=spec.pool_size)
            self.learner = PreferenceLearner(spec.task, spec.algo, teacher, config, spec.seed)

    def run(self, progress: Progress) -> TrialResult:
        """Ask the queries (checkpoint after each answer), then report the learned weights."""

        def on_answer(info: dict[str, Any]) -> None:
            _write_json(self.checkpoint, self.learner.state_dict())
            progress(info)

        self.learner.run(progress=on_answer)
        theta = np.asarray(self.learner.estimate(), dtype=float)
        return TrialResult(theta=theta.tolist(), feature_names=list(self.learner.feature_names))


def build(spec: TrialSpec, teacher: Teacher) -> EvaluativeTrial | PreferenceTrial:
    """The learner of a trial, by guidance type (resumed from its checkpoint if any)."""
    if spec.guidance == "evaluative":
        return EvaluativeTrial(spec, teacher)
    return PreferenceTrial(spec, teacher)


def renderer(spec: TrialSpec) -> SimClipRenderer:
    """The clip renderer of the trial's task."""
    return SimClipRenderer(spec.task)


def _set_aside(path: Path, exc: Exception) -> None:
    """Keep an unloadable checkpoint for inspection and start the trial over.

    Starting over is safe: the web teacher answers every already-answered query from the
    database at once (the seeded learner asks them again in the same order) and reuses
    the stored unanswered one, so the participant is asked nothing twice.
    """
    print(f"checkpoint {path} not loadable ({type(exc).__name__}: {exc}); replaying the trial")
    os.replace(path, path.with_name(path.name + ".unloadable"))


def _write_json(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data))
    os.replace(tmp, path)


def _float(value: Any) -> float | None:
    return None if value is None else float(value)

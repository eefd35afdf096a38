"""TEST-ONLY learner factory: the real learners, recording what the running learner uses.

``build`` builds the real trial learner (``app.workers.learners``) and wraps its ``run``
so that on the first progress report (the learner is running: it has taken a step) the
evaluative learner's query strategy and config are written to
``<checkpoint_dir>/running.json``. A test reads them back to see which parameters
reached the learner inside its worker process.
"""

from __future__ import annotations

import json
from typing import Any

from app.contracts.spec import Progress, TrialResult, TrialSpec
from app.workers import learners as real
from learners.teacher import Teacher

renderer = real.renderer


def _record(spec: TrialSpec, trial: Any, info: dict[str, Any]) -> None:
    path = spec.checkpoint_dir / "running.json"
    if path.exists() or not hasattr(trial.learner, "env"):
        return
    learner = trial.learner
    strategy = learner.env.strategy
    seen = {
        "algo": learner.algo,
        "strategy": strategy.name,
        "rank_threshold": getattr(strategy, "rank_threshold", None),
        "ucb_c": getattr(strategy, "ucb_c", None),
        "probability": getattr(strategy, "probability", None),
        "config_rank_threshold": learner.config.rank_threshold,
        "config_ucb_c": learner.config.ucb_c,
        "lambda_h": learner.config.lambda_h,
        "step": info.get("step"),
    }
    path.write_text(json.dumps(seen))


def build(spec: TrialSpec, teacher: Teacher) -> Any:
    """The real trial learner, recording its running parameters."""
    trial = real.build(spec, teacher)
    run = trial.run

    def recording_run(progress: Progress) -> TrialResult:
        def report(info: dict[str, Any]) -> None:
            _record(spec, trial, info)
            progress(info)

        return run(report)

    trial.run = recording_run
    return trial

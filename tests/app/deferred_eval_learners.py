"""TEST-ONLY learner factory: the scripted learners, with a final evaluation run after "done".

As ``tests/app/scripted_learners.py`` (not a learning algorithm), except that an
evaluative trial walks ``STEPS`` steps whatever its budget and hands its final evaluation
back (``TrialResult.evaluate``), which the worker runs after storing the trial as done
(and a new worker runs again through ``evaluate``, if the first died). The evaluation
waits until the test creates the file ``release-evaluation`` in the trial's checkpoint
folder, so a test can look at the trial (or kill its worker) meanwhile; it returns
``FINAL`` (return, success).
"""

from __future__ import annotations

import dataclasses
import time

from app.contracts.spec import TrialResult
from tests.app import scripted_learners
from tests.app.scripted_learners import ScriptedEvaluative, renderer  # noqa: F401

STEPS = 10
GATE = "release-evaluation"
FINAL = (12.5, 1.0)


class DeferredEvaluative(ScriptedEvaluative):
    """Two queries, then the trial is done; its evaluation waits for the gate file."""

    def run(self, progress) -> TrialResult:  # noqa: ANN001
        self.spec = dataclasses.replace(self.spec, budget=STEPS)
        super().run(progress)
        return TrialResult(evaluate=self.evaluate)

    def evaluate(self) -> tuple[float, float]:
        gate = self.spec.checkpoint_dir / GATE
        while not gate.exists():
            time.sleep(0.05)
        return FINAL


def build(spec, teacher):  # noqa: ANN001, ANN201
    """The deferred-evaluation learner for evaluative trials, the scripted one otherwise."""
    if spec.guidance == "evaluative":
        return DeferredEvaluative(spec, teacher)
    return scripted_learners.build(spec, teacher)

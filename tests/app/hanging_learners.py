"""TEST-ONLY learner factory: the scripted learners, with one that hangs once.

As ``tests/app/scripted_learners.py`` (not a learning algorithm), except that an
evaluative trial's first worker hangs after its first answer: it leaves the file ``HUNG``
in the trial's checkpoint folder and then waits forever, taking no step, asking nothing
and writing no heartbeat. A worker started again for the trial finds the file and walks
on to the end (the answers given so far come back from the database, as after a crash).
"""

from __future__ import annotations

import os
import threading

from tests.app import scripted_learners
from tests.app.scripted_learners import ScriptedEvaluative, renderer  # noqa: F401

HUNG = "hung"


class HangingEvaluative(ScriptedEvaluative):
    """The scripted evaluative learner whose first worker hangs after the first answer."""

    def run(self, progress):  # noqa: ANN001, ANN201
        marker = self.spec.checkpoint_dir / HUNG

        def watched(info):  # noqa: ANN001, ANN202
            if self.answers and not marker.exists():
                marker.write_text(str(os.getpid()))
                threading.Event().wait()  # hangs: no step, no query, no heartbeat
            progress(info)

        return super().run(watched)


def build(spec, teacher):  # noqa: ANN001, ANN201
    """The hanging learner for evaluative trials, the scripted one otherwise."""
    if spec.guidance == "evaluative":
        return HangingEvaluative(spec, teacher)
    return scripted_learners.build(spec, teacher)

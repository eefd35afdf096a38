"""TEST-ONLY learner factory: scripted learners that ask through the real teacher interface.

Not a learning algorithm. The study server's API tests use it to drive the web teacher,
the worker processes and the supervisor quickly and deterministically, without training
a network. It asks an evaluative query every ``QUERY_EVERY`` steps (or ``budget``
preference comparisons) and draws its clips as a moving dot (no MuJoCo). The real
learners (``app.workers.learners``) are used by the demo, the bot test and the browser
tests. Select it with ``DUALGUIDE_LEARNER_FACTORY=tests/app/scripted_learners.py``.
"""

from __future__ import annotations

import time

import numpy as np

from app.contracts.spec import CatchClip, TrialResult, TrialSpec
from learners.teacher import EvaluativeQuery, Segment, Teacher

QUERY_EVERY = 5
STEP_SECONDS = 0.01


class DotRenderer:
    """Frames of a dot whose position is the snapshot value (an int step)."""

    fps = 10.0

    def frames(self, snapshots: list) -> list[np.ndarray]:
        out = []
        for snap in snapshots or [0]:
            frame = np.full((120, 160, 3), 235, dtype=np.uint8)
            x = 10 + (int(snap) * 7) % 140
            frame[50:70, x : x + 12] = (47, 111, 222)
            out.append(frame)
        return out


class ScriptedEvaluative:
    """Walks ``budget`` steps, asking ``teacher.evaluate`` every QUERY_EVERY steps."""

    def __init__(self, spec: TrialSpec, teacher: Teacher) -> None:
        self.spec, self.teacher = spec, teacher
        self.answers: list[int] = []

    def run(self, progress) -> TrialResult:  # noqa: ANN001
        since: list[int] = []
        for step in range(self.spec.budget):
            time.sleep(STEP_SECONDS)
            since.append(step)
            if step % QUERY_EVERY == QUERY_EVERY - 1:
                g = np.array([step % 2, (step // 2) % 2, 1], dtype=bool)
                query = EvaluativeQuery(
                    step=step,
                    state=np.zeros(3),
                    action=np.zeros(2),
                    abstract_state=g,
                    recent_snapshots=list(since),
                )
                self.answers.append(self.teacher.evaluate(query))
                since = []
            progress({"step": step + 1})
        good = sum(1 for a in self.answers if a > 0)
        return TrialResult(final_return=float(good), final_success=float(good > 0))


class ScriptedPreference:
    """Asks ``budget`` comparisons between two scripted segments."""

    feature_names = ["inside(gripper, target)", "left(gripper, redLine)", "dropped(ball)"]

    def __init__(self, spec: TrialSpec, teacher: Teacher) -> None:
        self.spec, self.teacher = spec, teacher

    def run(self, progress) -> TrialResult:  # noqa: ANN001
        theta = np.zeros(3)
        for i in range(self.spec.budget):
            fa, fb = np.eye(3)[i % 3], np.eye(3)[(i + 1) % 3]
            a = Segment(
                np.zeros((2, 3)), np.zeros((2, 2)), fa, snapshots=[i, i + 1], meta={"step": i}
            )
            b = Segment(np.zeros((2, 3)), np.zeros((2, 2)), fb, snapshots=[i + 5, i + 6])
            winner, loser = (fa, fb) if self.teacher.compare(a, b) == 0 else (fb, fa)
            theta += winner - loser
            progress({"queries": i + 1})
            time.sleep(STEP_SECONDS)
        norm = np.linalg.norm(theta) or 1.0
        return TrialResult(theta=(theta / norm).tolist(), feature_names=list(self.feature_names))


def build(spec: TrialSpec, teacher: Teacher):  # noqa: ANN201
    """The scripted learner of the trial's guidance type."""
    return (
        ScriptedEvaluative(spec, teacher)
        if spec.guidance == "evaluative"
        else ScriptedPreference(spec, teacher)
    )


def renderer(spec: TrialSpec) -> DotRenderer:
    """The dot renderer."""
    return DotRenderer()


class DotCatch:
    """Catch material of the scripted trials: a dot moving right (success) or left, and a
    pair of segments whose feature sums differ clearly under the first feature."""

    def scripted_clip(self, success: bool, rng) -> CatchClip:  # noqa: ANN001
        snapshots = list(range(0, 10)) if success else list(range(19, 9, -1))
        # the abstract state where the dot ends, of the scripted queries' three predicates
        return CatchClip(snapshots, np.array([snapshots[-1] % 2, success, 1], dtype=bool))

    def clear_pair(self, rng) -> tuple[Segment, Segment]:  # noqa: ANN001
        good = Segment(np.zeros((2, 3)), np.zeros((2, 2)), np.array([5.0, 0, 0]), snapshots=[1, 2])
        bad = Segment(np.zeros((2, 3)), np.zeros((2, 2)), np.array([-5.0, 0, 0]), snapshots=[8, 9])
        return good, bad


def catch_source(spec: TrialSpec, trial_learner) -> DotCatch:  # noqa: ANN001
    """The scripted trials' catch material."""
    return DotCatch()

"""Pairwise preference as the study server knows it (appendix 3 and 4.3): 1 / 2 between clips.

The page shows two clips and the participant presses 1 (the first is better, answer 0) or
2 (the second, answer 1). A trial's budget is queries (Table 5: 60 Reaching-Sim /
Lunar-Lander, 70 Placing-Sim); its learner is ``learners.preference`` (DRPL, DRPL-SS,
random_fragment, full_trajectory) with the task's Table 5 preset and the condition's
parameters (queries per dimension, fragment length); ``pool_size`` (Table 5: 120) may be
lowered by the server setting ``preference_pool_size`` for quick demos and tests. It
checkpoints after each answer. The learned reward (theta with its feature names) is shown
after each trial and beside survey question 2.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from app.analysis.measures import PREFERENCE_MEASURES
from app.guidance.base import ConditionPreset, GuidanceType, Key, config_overrides
from app.services.protocol import TASK_DESCRIPTIONS, SurveyQuestion
from app.workers.spec import CatchQuery, CatchSource, Progress, TrialResult, TrialSpec
from app.workers.trial_files import resume, write_json
from learners import catalog
from learners.teacher import Teacher


class Preference(GuidanceType):
    """Pairwise preference: which of two clips is better."""

    name = catalog.PREFERENCE
    title = "Preference (1 / 2)"
    # what the study compares and asks afterwards (appendix 4.3)
    conditions = (
        ConditionPreset("DRPL", catalog.DRPL),
        ConditionPreset("random_fragment", catalog.RANDOM_FRAGMENT),
        ConditionPreset("DRPL-SS", catalog.DRPL_SS),
    )
    budget_unit = "queries"
    survey_item = SurveyQuestion(
        "I",
        "Does the final learned reward function match your expectation?",
        "extremely unmatched",
        "extremely matched",
    )
    measures = PREFERENCE_MEASURES
    shows_reward = True
    acts_in_task = False  # clips of the pool only: a real task's trial does not hold the arm
    # what the page shows: two clips side by side, no motion between queries
    clips = 2
    shows_motion = False
    ask = "Which clip shows better behaviour?"
    keys = (
        Key("1", 0, "The first clip is better", "Clip 1 is better", "good"),
        Key("2", 1, "The second clip is better", "Clip 2 is better", "good"),
    )

    def instructions(self, task: str) -> str:
        """Appendix 4.3's instructions with the task's description."""
        return (
            "Thanks for participating in the human-robot study! In this study, you will watch "
            "recorded robot trajectories and provide preference signals.\n\n"
            f"{TASK_DESCRIPTIONS[task]}\n\n"
            "Watch the clips and select the one in which better things happen. Only decide on "
            "events you actually witness. Don't worry about how the agent got into the "
            "situation it is in, just focus on what happens in the clip itself. If you find "
            "the first clip is better, then press the 1 key. If you find the second clip is "
            "better, then press the 2 key."
        )

    def query_features(self, info: Mapping[str, Any] | None) -> list[list[float]] | None:
        """The two segments' feature sums (scripted participants answer by them)."""
        info = info or {}
        if "features_a" not in info:
            return None
        return [info["features_a"], info["features_b"]]

    def build_trial(self, spec: TrialSpec, teacher: Teacher) -> PreferenceTrial:
        """A preference learner asking ``spec.budget`` queries."""
        return PreferenceTrial(spec, teacher)

    def catch_query(self, source: CatchSource, rng: Any) -> CatchQuery:
        """A pair with a clear winner under the true reward, the winner first or second
        at random (expects its key: 1 -> answer 0, 2 -> answer 1)."""
        better, worse = source.clear_pair(rng)
        first_better = bool(rng.random() < 0.5)
        a, b = (better, worse) if first_better else (worse, better)
        return CatchQuery(
            clips=[list(a.snapshots or []), list(b.snapshots or [])],
            expected=0 if first_better else 1,
            info={
                "catch": "clear pair",
                "features_a": np.asarray(a.features, dtype=float).tolist(),
                "features_b": np.asarray(b.features, dtype=float).tolist(),
            },
        )


class PreferenceTrial:
    """A DRPL / random_fragment / DRPL-SS learner asking ``budget`` queries.

    Offers look-ahead (:class:`app.workers.spec.OffersLookAhead`) and its pool's moments
    for drawing ahead (:class:`app.workers.spec.OffersMoments`).
    """

    def __init__(self, spec: TrialSpec, teacher: Teacher) -> None:
        from learners.preference import PreferenceLearner, preset

        self.spec = spec
        self.checkpoint = spec.checkpoint_dir / "preference.json"
        self.learner = resume(
            self.checkpoint,
            lambda: PreferenceLearner.from_state(json.loads(self.checkpoint.read_text()), teacher),
            teacher,
            lambda learner: len(learner.answers),
        )
        if self.learner is None:
            changes: dict[str, Any] = {"queries": spec.budget, **config_overrides(spec)}
            if spec.pool_size:
                changes["pool_size"] = spec.pool_size
            if spec.pool_cache_dir is not None:
                changes["cache_dir"] = str(spec.pool_cache_dir)
            config = preset(spec.task).with_(**changes)
            self.learner = PreferenceLearner(spec.task, spec.algo, teacher, config, spec.seed)

    def look_ahead_learner(self) -> Any:
        """The learner itself: it learns possible answers ahead (``look_ahead``)."""
        return self.learner

    def moments(self) -> Iterable[Any]:
        """The pool's recorded moments, one trajectory after another."""
        return self.learner.pool.snapshots()

    def run(self, progress: Progress) -> TrialResult:
        """Ask the queries (checkpoint after each answer), then report the learned weights."""

        def on_answer(info: dict[str, Any]) -> None:
            write_json(self.checkpoint, self.learner.state_dict())
            progress(info)

        self.learner.run(progress=on_answer)
        theta = np.asarray(self.learner.estimate(), dtype=float)
        return TrialResult(theta=theta.tolist(), feature_names=list(self.learner.feature_names))


GUIDANCE = Preference()

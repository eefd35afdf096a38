"""TEST-ONLY guidance type: a 1-5 rating of one clip, added from outside the product.

It proves the one teacher seam (``Teacher.ask``) and the guidance registry: everything the
server, the catalog, the page and the exports need comes from this module and its partial
(``templates/guidance/rating.html``), none of it from a product file. Select it with
``DUALGUIDE_GUIDANCE_PLUGINS=tests.plugins.rating``.

Not a learning algorithm. A trial rolls a policy in the task's environment (Reaching-Sim in
the tests) with no learning: ``random`` draws uniform actions scaled by the condition's
``action_scale``, ``still`` sends zero actions. Every ``STEPS_PER_CLIP`` steps it asks one
:class:`RatingQuery` through ``teacher.ask``; its result is the mean rating, stored as the
trial's ``final_return`` (the trials export's column).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from app.contracts.protocol import TASK_DESCRIPTIONS, SurveyQuestion
from app.contracts.spec import Progress, TrialResult, TrialSpec
from app.guidance.base import ConditionPreset, GuidanceType, Key
from learners import catalog
from learners.teacher import Teacher

NAME = "rating"
RATINGS = (1, 2, 3, 4, 5)
RANDOM, STILL = "random", "still"
STEPS_PER_CLIP = 8
DEFAULT_QUERIES = 3

ACTION_SCALE = catalog.Param(
    "action_scale",
    float,
    0.0,
    1.0,
    "",
    lambda task, algo: 1.0,
    "share of the action range the random policy draws from",
)


@dataclass
class RatingQuery:
    """One clip to rate from 1 (very bad) to 5 (very good).

    snapshots: the environment snapshots of the clip's steps, oldest first.
    step: the trial's environment step at the clip's end.
    """

    snapshots: list[Any] = field(default_factory=list)
    step: int = 0

    kind: ClassVar[str] = NAME
    answers: ClassVar[tuple[int, ...]] = RATINGS
    stops_at_step: ClassVar[bool] = False
    abstract_state: ClassVar[None] = None

    @property
    def clips(self) -> list[list[Any]]:
        """The one clip."""
        return [self.snapshots]

    def record(self) -> dict[str, Any]:
        """How many steps the clip shows (the export's ``clip_steps``)."""
        return {"clip_steps": len(self.snapshots)}


class Rating(GuidanceType):
    """A 1-5 rating of one clip of the robot."""

    name = NAME
    title = "Rating (1-5)"
    keys = tuple(
        Key(str(n), n, f"Rate the clip {n} of 5", f"{n}", "good" if n > 3 else "neutral")
        for n in RATINGS
    )
    budget_unit = "queries"
    conditions = (
        ConditionPreset("Random", RANDOM),
        ConditionPreset("Still", STILL),
    )
    clips = 1
    shows_motion = False
    ask = "How well does the robot do in this clip? Rate it from 1 to 5."
    survey_item = SurveyQuestion(
        "I",
        "How well did the robot do overall?",
        "extremely badly",
        "extremely well",
    )
    measures = ()
    catalog_entry = catalog.GuidanceAlgos(
        NAME, (RANDOM, STILL), budget=DEFAULT_QUERIES, params={RANDOM: (ACTION_SCALE,)}
    )
    template_folder = Path(__file__).resolve().parent / "templates"

    def instructions(self, task: str) -> str:
        """What the participant does, with the task's description."""
        return (
            f"{TASK_DESCRIPTIONS[task]}\n\n"
            "You will watch short clips of the robot. Rate each clip by pressing a key from "
            "1 (very bad) to 5 (very good)."
        )

    def build_trial(self, spec: TrialSpec, teacher: Teacher) -> RatingTrial:
        """A rollout asking ``spec.budget`` ratings."""
        return RatingTrial(spec, teacher)

    def answer_columns(self, query_info: dict[str, Any] | None) -> dict[str, Any]:
        """The rated clip's length in steps."""
        return {"clip_steps": int((query_info or {}).get("clip_steps", -1))}


class RatingTrial:
    """Rolls the condition's policy in the task and asks ``spec.budget`` ratings."""

    def __init__(self, spec: TrialSpec, teacher: Teacher) -> None:
        self.spec, self.teacher = spec, teacher
        self.ratings: list[int] = []

    def run(self, progress: Progress) -> TrialResult:
        """Ask every rating; the result is their mean (``final_return``)."""
        import sim

        env = sim.make(self.spec.task)
        rng = np.random.default_rng(self.spec.seed)
        scale = float(self.spec.params.get(ACTION_SCALE.name, 1.0))
        step = 0
        try:
            env.reset(seed=self.spec.seed)
            for i in range(self.spec.budget):
                snapshots = [env.snapshot()]
                for _ in range(STEPS_PER_CLIP):
                    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
                    if self.spec.algo == RANDOM:
                        low, high = env.action_space.low, env.action_space.high
                        action = (scale * rng.uniform(low, high)).astype(action.dtype)
                    _, _, terminated, truncated, _ = env.step(action)
                    step += 1
                    snapshots.append(env.snapshot())
                    if terminated or truncated:
                        env.reset(seed=int(rng.integers(2**31)))
                        break
                self.ratings.append(int(self.teacher.ask(RatingQuery(snapshots, step))))
                progress({"queries": i + 1})
        finally:
            env.close()
        return TrialResult(final_return=float(np.mean(self.ratings)) if self.ratings else None)


GUIDANCE = Rating()

"""Evaluative feedback as the study server knows it (appendix 2 and 4.1): U / T / Y on one clip.

The robot stops when it asks; the page shows what it just did and the participant presses
U (good, +1), T (bad, -1) or Y (no feedback, 0). A trial's budget is environment steps
(Table 4's human-study 1,250 Reaching / 2,500 Placing); its learner is
``learners.evaluative`` (EF-p%, DREF, SAC) with the task's Table 4 preset, the condition's
parameters (k, c, lambda; p selects EF's rate) and a replay buffer sized to the budget
(Table 4's 1e6 would allocate memory a 1,250-step trial never uses). It checkpoints after
every answered query (once the queried step's transition is stored).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from app.contracts.measures import EVALUATIVE_MEASURES
from app.contracts.protocol import TASK_DESCRIPTIONS, SurveyQuestion
from app.contracts.spec import CatchQuery, CatchSource, Progress, TrialResult, TrialSpec
from app.contracts.transitions import FOLDER, RecordedEpisodes, TransitionLog, recorded_episodes
from app.contracts.trial_files import as_float, resume
from app.guidance.base import ConditionPreset, GuidanceType, Key, config_overrides
from learners import catalog
from learners.teacher import Teacher


class Evaluative(GuidanceType):
    """Evaluative feedback: +1 / -1 / 0 on what the robot just did."""

    name = catalog.EVALUATIVE
    title = "Evaluative feedback (U / T / Y)"
    keys = (
        Key("U", 1, "Good: the behaviour is desirable", "Good", "good"),
        Key("T", -1, "Bad: the behaviour is undesirable", "Bad", "bad"),
        Key("Y", 0, "No feedback: the question makes no sense", "No feedback", "neutral"),
    )
    budget_unit = "steps"
    conditions = (
        ConditionPreset("EF-50%", "ef-50"),
        ConditionPreset("EF-25%", "ef-25"),
        ConditionPreset("DREF", catalog.DREF),
    )
    clips = 1
    shows_motion = True
    ask = "The robot has stopped and asks: was what it just did good or bad?"
    survey_item = SurveyQuestion(
        "I",
        "How intelligent was the robot's decision during the training?",
        "extremely unintelligent",
        "extremely intelligent",
    )
    measures = EVALUATIVE_MEASURES
    counts_no_feedback = True
    catch_queries = True

    def instructions(self, task: str) -> str:
        """Appendix 4.1's instructions with the task's description."""
        return (
            "Thank you for participating in the human-robot study! In this study, you will "
            "train a robot to perform a given task, by providing guidance signals.\n\n"
            f"{TASK_DESCRIPTIONS[task]}\n\n"
            "You will be watching a robot that is learning to do the task described above. "
            "The robot will ask for your guidance when it stops, and please provide your "
            "feedback. Please give positive feedback if observed behavior is desirable by "
            "pressing the U key, negative feedback if observed behavior is undesirable by "
            "pressing the T key, no feedback if you think the query does not make sense by "
            "pressing the Y key."
        )

    def build_trial(self, spec: TrialSpec, teacher: Teacher) -> EvaluativeTrial:
        """An EF / DREF / SAC learner for ``spec.budget`` steps."""
        return EvaluativeTrial(spec, teacher)

    def recorded_episodes(self, checkpoint_dir: Path) -> RecordedEpisodes | None:
        """The learner's episodes, step by step with the answers (:class:`EvaluativeTrial`
        logs them)."""
        return recorded_episodes(checkpoint_dir)

    def catch_query(self, source: CatchSource, rng: Any) -> CatchQuery:
        """The task's scripted controller reaching the goal (expects U, +1) or driving
        away from it (expects T, -1), each half of the time."""
        success = bool(rng.random() < 0.5)
        clip = source.scripted_clip(success, rng)
        return CatchQuery(
            clips=[clip.snapshots],
            expected=1 if success else -1,
            info={"catch": "success" if success else "failure"},
            abstract_state=[int(bool(v)) for v in np.asarray(clip.abstract_state).ravel()],
        )


def learner_algo(spec: TrialSpec) -> str:
    """The learner's algorithm name: EF's rate comes from the condition's p."""
    if "p" in spec.params:
        return catalog.ef_name(float(spec.params["p"]))
    return spec.algo


class EvaluativeTrial:
    """An EF / DREF learner trained for ``budget`` environment steps, checkpointed per answer.

    Every step goes to the trial's :class:`~app.contracts.transitions.TransitionLog` (in its
    checkpoint folder), flushed right before each checkpoint.
    """

    def __init__(self, spec: TrialSpec, teacher: Teacher) -> None:
        from learners.evaluative import PRESETS, build_learner, load_learner

        self.spec = spec
        self.teacher = teacher
        self.branches: Any = None  # look-ahead branches, once the worker asks for them
        self.checkpoint = spec.checkpoint_dir / "evaluative.pt"
        self.learner = resume(
            self.checkpoint,
            lambda: load_learner(self.checkpoint, teacher),
            teacher,
            lambda learner: learner.stats()["queries"],
        )
        if self.learner is None:
            config = PRESETS[spec.task].replace(
                total_steps=spec.budget,
                buffer_size=max(spec.budget + 100, 1000),
                **config_overrides(spec),
            )
            algo = learner_algo(spec)
            self.learner = build_learner(spec.task, algo, teacher, config, spec.seed)
        env = self.learner.env
        self.transitions = TransitionLog(
            spec.checkpoint_dir / FOLDER, env.observation_space, env.action_space
        )
        env.on_transition = self.transitions.append

    def run(self, progress: Progress) -> TrialResult:
        """Train to the budget; the final policy's evaluation is handed back to run later.

        The worker stores the trial as done first and evaluates after (``TrialResult.evaluate``):
        measured in the browser (``bench.browser_wait``, "last key -> trial done"), the
        evaluation (a fresh env and ``eval_episodes`` episodes) was most of a participant's
        wait between their last answer and the trial-done page.
        """

        def on_step(info: dict[str, Any]) -> None:
            if info.get("queried"):
                self.transitions.flush()
                self.learner.save(self.checkpoint)
            progress(info)

        if self.branches is None:
            self.learner.learn(self.spec.budget, progress=on_step)
        else:
            from learners.evaluative.branching import learn_with_branches

            self.learner = learn_with_branches(
                self.learner,
                self.branches,
                self.teacher.evaluate,
                on_step,
                on_adopt=self._adopt,
            )
        self.transitions.flush()
        self.learner.save(self.checkpoint)
        return TrialResult(
            extra={"stats": self.learner.stats()},
            evaluate=self.evaluate if self.spec.eval_episodes > 0 else None,
        )

    def look_ahead_branches(self, moments: Any = None) -> Any:
        """Branches for the answers of each query (:mod:`learners.evaluative.branching`).

        Only where a branch can step exactly as the learner would: a simulated task whose
        env copies its exact state (not a real arm: a branch would drive it; not Lunar-Lander:
        Box2D's contact state cannot be copied). Also for a trial that never trains (its
        budget within ``learning_starts``): each answer's next steps are then the same, but
        a branch's next query, with its clip, is ready before the answer
        (:mod:`app.services.next_query`). Spare learners are built like this one.
        """
        from learners.evaluative import build_learner
        from learners.evaluative.branching import Branches, Relay
        from sim.catalog import task as catalog_task

        base = self.learner.env.unwrapped
        if catalog_task(self.spec.task).real or not hasattr(base, "exact_state"):
            return None
        learner = self.learner
        if self.branches is None:
            self.branches = Branches(
                lambda: build_learner(
                    learner.task, learner.algo, Relay(moments), learner.config, learner.seed
                ),
                self.spec.budget,
                moments=moments,
            )
        return self.branches

    def _adopt(self, branch: Any) -> None:
        """A branch becomes the learner: its steps go to the step log, and its next ones."""
        for row in branch.transitions:
            self.transitions.append(**row)
        branch.learner.env.on_transition = self.transitions.append
        self.learner = branch.learner

    def evaluate(self) -> tuple[float | None, float | None]:
        """(mean return, success rate) of the final policy over ``eval_episodes`` episodes."""
        mean_return, success = self.learner.evaluate_policy(self.spec.eval_episodes)
        return as_float(mean_return), as_float(success)


GUIDANCE = Evaluative()

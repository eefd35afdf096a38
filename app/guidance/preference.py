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

from app.contracts.measures import PREFERENCE_MEASURES
from app.contracts.protocol import TASK_DESCRIPTIONS, SurveyQuestion
from app.contracts.spec import CatchQuery, CatchSource, Progress, TrialResult, TrialSpec
from app.contracts.transitions import DatasetEpisode, RecordedEpisodes
from app.contracts.trial_files import resume, write_json
from app.guidance.base import ConditionPreset, GuidanceType, Key, config_overrides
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
    caches_clips = True  # every trial of the task shows fragments of the same pool
    catch_queries = True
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
                "a": _fragment(a.meta),
                "b": _fragment(b.meta),
                "features_a": np.asarray(a.features, dtype=float).tolist(),
                "features_b": np.asarray(b.features, dtype=float).tolist(),
            },
        )

    def shown_episodes(self, task: str, settings: Any) -> RecordedEpisodes:
        """The pool the study's trials compared fragments of, one episode per trajectory
        (episode i is the pool's trajectory i, the id a preference answer names).

        A pooled trajectory holds T rows (s_t, a_t, r_t), and one that terminated has its
        final state as a last row with a zero action (``collect_episode``): its episode
        is rows 0..T-1 as observations and the T - 1 steps between them (the last row's
        action is dropped: what follows it was not recorded), terminated when the
        trajectory ended before the pool's horizon, truncated otherwise. ``infos``:
        ``abstract_state`` of each row's state; ``step`` the row index (the fragments'
        start / end count rows).
        """
        pool = study_pool(task, settings)
        horizon = pool.meta.get("horizon")
        observation_space, action_space = _spaces(task)
        episodes = []
        for i, t in enumerate(pool.trajectories):
            n = len(t) - 1
            ended = horizon is not None and len(t) != int(horizon)
            episodes.append(
                DatasetEpisode(
                    observations=np.asarray(t.states, dtype=observation_space.dtype),
                    actions=np.asarray(t.actions[:n], dtype=action_space.dtype),
                    rewards=np.asarray(t.env_rewards[:n], dtype=np.float64),
                    terminations=np.arange(n) == n - 1 if ended else np.zeros(n, bool),
                    truncations=np.zeros(n, bool) if ended else np.arange(n) == n - 1,
                    infos={
                        "step": np.arange(len(t), dtype=np.int64),
                        "abstract_state": np.asarray(t.abstract_states, dtype=bool),
                    },
                    metadata={
                        "trajectory": i,
                        "policy": t.policy,
                        "success": bool(t.success),
                    },
                )
            )
        return RecordedEpisodes(episodes, observation_space, action_space)

    def answer_columns(self, query_info: Mapping[str, Any] | None) -> dict[str, Any]:
        """The compared fragments: trajectory id (the dataset's episode), start and end row,
        of the first (``a_``) and the second clip (``b_``)."""
        info = query_info or {}
        columns: dict[str, Any] = {}
        for side in ("a", "b"):
            meta = _fragment(info.get(side) or {})
            for name in ("trajectory", "start", "end"):
                columns[f"{side}_{name}"] = meta.get(name, -1)
        return columns


def _fragment(meta: Mapping[str, Any] | None) -> dict[str, int]:
    """A segment's place in the pool (trajectory, start, end), from its ``meta``."""
    meta = meta or {}
    return {k: int(meta[k]) for k in ("trajectory", "start", "end") if k in meta}


def pool_changes(pool_size: int, cache_dir: Any) -> dict[str, Any]:
    """The preset changes that pick a trial's pool: the server's pool size and cache."""
    changes: dict[str, Any] = {}
    if pool_size:
        changes["pool_size"] = pool_size
    if cache_dir is not None:
        changes["cache_dir"] = str(cache_dir)
    return changes


def study_pool(task: str, settings: Any) -> Any:
    """The trajectory pool the server's preference trials of ``task`` use."""
    from learners.preference import preset
    from learners.preference.pool import config_pool
    from learners.preference.robot_pool import load_robot_pool
    from sim.catalog import REAL_TASK_NAMES

    config = preset(task).with_(**pool_changes(settings.preference_pool_size, settings.cache))
    if task in REAL_TASK_NAMES:
        return load_robot_pool(task, cache_dir=config.resolved_cache_dir())
    return config_pool(task, config, progress=False)


def _spaces(task: str) -> tuple[Any, Any]:
    """The observation and action spaces of ``task`` (of its simulated twin: no arm)."""
    import sim
    from sim.catalog import twin

    env = sim.make(twin(task))
    try:
        return env.observation_space, env.action_space
    finally:
        env.close()


class PreferenceTrial:
    """A DRPL / random_fragment / DRPL-SS learner asking ``budget`` queries.

    Offers look-ahead (:class:`app.contracts.spec.OffersLookAhead`) and its pool's moments
    for drawing ahead (:class:`app.contracts.spec.OffersMoments`).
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
            changes: dict[str, Any] = {
                "queries": spec.budget,
                **config_overrides(spec),
                **pool_changes(spec.pool_size, spec.pool_cache_dir),
            }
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

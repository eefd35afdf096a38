"""The env wrapper where the evaluative learner asks: the query happens at the env step.

After each step the wrapper computes the abstract state g from the task's scene graph (by
default from the observation after the step with a_t, as the authors' code does; or from the
state before it: ``abstract_state_after``), lets the query strategy decide, and if it asks, sends an
:class:`~learners.teacher.EvaluativeQuery` to the teacher and waits for the answer. The
label (0 where no query was made) leaves through ``info["feedback"]`` and lands in the
replay buffer on that step's transition. It also keeps the counts the learner logs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from learners.evaluative.strategies import QueryStrategy
from learners.evaluative.tasks import SceneGraphFn, is_miss, is_success, supports_snapshots
from learners.teacher import BAD, GOOD, NO_FEEDBACK, EvaluativeQuery, Teacher

# A clip never spans more than this many steps (DREF can go long without asking).
MAX_CLIP_SNAPSHOTS = 100


class TeacherAnswerError(ValueError):
    """A teacher returned something other than +1, -1 or 0."""


@dataclass
class FeedbackCounts:
    """What the learner has done and been told so far (all part of checkpoints)."""

    steps: int = 0
    episodes: int = 0
    queries: int = 0
    positive: int = 0
    negative: int = 0
    no_feedback: int = 0
    cumulative_reward: float = 0.0
    episode_return: float = 0.0
    episode_steps: int = 0
    last_episode_return: float = float("nan")
    train_successes: int = 0
    train_misses: int = 0

    @property
    def feedback(self) -> int:
        """Answers that carried feedback (+1 or -1)."""
        return self.positive + self.negative


class FeedbackEnv(gym.Wrapper):
    """Asks the teacher at the env step when the query strategy says so.

    env: the task env (``sim.make`` or the fallback).
    task: its name (for the success rule).
    teacher: who answers (may be None for a strategy that never asks).
    strategy: when to ask.
    scene_graph: g = scene_graph(s, a).
    human_value: H(s, a) for an env-space action, given once the learner exists; DREF's
        aRPE needs the human critic's value on each answered query.
    record_snapshots: keep ``env.snapshot()`` after every step (and after reset) so a query
        carries the clip since the previous query: oldest first, from the state at the
        previous query (or episode start) to the state after the queried action. A teacher
        with a ``moment_recorded(snapshot)`` method is handed each one as it is kept (the
        web teacher draws its frame while the learner goes on, so a query's clip is mostly
        drawn when it is asked).
    abstract_state_after: g = scene_graph(s_{t+1}, a_t) (True, the authors' rule) or
        scene_graph(s_t, a_t) (False, this project's earlier rule).
    reward_scale: the reward returned to the learner is the task's times this; counts and
        logs stay in task units.

    ``on_transition`` (None, or set by the owner) is called after every step with keyword
    arguments: step, episode, episode_step (1 for the first step after a reset),
    observation, action, reward (task units), next_observation, terminated, truncated,
    queried, answer (0 where not asked) and abstract_state (the study server keeps them
    for its dataset export).
    """

    def __init__(
        self,
        env: gym.Env,
        task: str,
        teacher: Teacher | None,
        strategy: QueryStrategy,
        scene_graph: SceneGraphFn,
        record_snapshots: bool = False,
        abstract_state_after: bool = True,
        reward_scale: float = 1.0,
    ) -> None:
        super().__init__(env)
        self.abstract_state_after = bool(abstract_state_after)
        self.reward_scale = float(reward_scale)
        self.task = task
        self.teacher = teacher
        self.strategy = strategy
        self.scene_graph = scene_graph
        self.human_value: Callable[[np.ndarray, np.ndarray], float] = lambda s, a: 0.0
        self.record_snapshots = record_snapshots and supports_snapshots(env)
        self.counts = FeedbackCounts()
        self.last_obs: np.ndarray | None = None
        self.snapshots: list[Any] = []
        self.last_queried = False
        self.last_label = NO_FEEDBACK
        self.last_reward = 0.0
        self.last_done = False
        self.last_success = False
        self.last_miss = False
        self.last_abstract_state: np.ndarray | None = None
        self.on_transition: Callable[..., None] | None = None

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (the clip restarts with it)."""
        obs, info = self.env.reset(**kwargs)
        self.last_obs = np.asarray(obs)
        self.counts.episode_return = 0.0
        self.counts.episode_steps = 0
        self.snapshots = []
        self._record()
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Step the env, then ask the teacher if the strategy says so."""
        state = self.last_obs
        obs, reward, terminated, truncated, info = self.env.step(action)
        c = self.counts
        c.steps += 1
        c.episode_steps += 1
        c.cumulative_reward += float(reward)
        c.episode_return += float(reward)
        self._record()
        del self.snapshots[:-MAX_CLIP_SNAPSHOTS]
        assert state is not None, "step() before reset()"
        info = dict(info)
        info["feedback"] = self._maybe_query(state, np.asarray(action), np.asarray(obs), info)
        self.last_label, self.last_reward = info["feedback"], float(reward)
        self.last_done = bool(terminated or truncated)
        self.last_success = self.last_done and is_success(self.task, info, c.episode_return)
        self.last_miss = is_miss(self.task, info, bool(terminated))
        c.train_misses += int(self.last_miss)
        if self.on_transition is not None:
            self.on_transition(
                step=c.steps,
                episode=c.episodes,
                episode_step=c.episode_steps,
                observation=state,
                action=action,
                reward=float(reward),
                next_observation=obs,
                terminated=bool(terminated),
                truncated=bool(truncated),
                queried=self.last_queried,
                answer=self.last_label,
                abstract_state=self.last_abstract_state,
            )
        if self.last_done:
            c.episodes += 1
            c.last_episode_return = c.episode_return
            c.train_successes += int(self.last_success)
        self.last_obs = np.asarray(obs)
        return obs, float(reward) * self.reward_scale, terminated, truncated, info

    def _maybe_query(
        self, state: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any]
    ) -> int:
        abstract_state = self.scene_graph(next_obs if self.abstract_state_after else state, action)
        self.last_abstract_state = abstract_state
        self.last_queried = self.strategy.should_query(abstract_state)
        if not self.last_queried:
            return NO_FEEDBACK
        if self.teacher is None:
            raise TeacherAnswerError(f"strategy {self.strategy.name!r} asks but no teacher is set")
        c = self.counts
        query = EvaluativeQuery(
            step=c.steps,
            state=np.array(state),
            action=np.array(action),
            abstract_state=abstract_state,
            recent_snapshots=list(self.snapshots),
            info={"episode": c.episodes, "episode_step": c.episode_steps, **info},
        )
        answer = self.teacher.evaluate(query)
        if answer not in (GOOD, BAD, NO_FEEDBACK):
            raise TeacherAnswerError(f"teacher answered {answer!r}; expected +1, -1 or 0")
        answer = int(answer)
        c.queries += 1
        if answer == GOOD:
            c.positive += 1
        elif answer == BAD:
            c.negative += 1
        else:
            c.no_feedback += 1
        # Every answer goes to the strategy; whether a "no feedback" counts is its rule.
        self.strategy.observe(abstract_state, answer, self.human_value(state, action))
        self.snapshots = self.snapshots[-1:]
        return answer

    def state_dict(self) -> dict[str, Any]:
        """Counts, the last observation and the strategy (the clip buffer is not kept)."""
        return {
            "counts": asdict(self.counts),
            "last_obs": self.last_obs,
            "strategy": self.strategy.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`state_dict`; the clip restarts at the restored state."""
        self.counts = FeedbackCounts(**state["counts"])
        self.last_obs = state["last_obs"]
        self.strategy.load_state_dict(state["strategy"])
        self.snapshots = []
        self._record(announce=False)

    def _record(self, announce: bool = True) -> None:
        """Keep the env's present moment for the next query's clip (if snapshots are kept).

        announce: hand it to the teacher's ``moment_recorded`` (not while a checkpoint is
        loaded, and never for a strategy that does not ask: plain SAC's clips are never shown).
        """
        if not self.record_snapshots:
            return
        snapshot = self.env.unwrapped.snapshot()
        self.snapshots.append(snapshot)
        recorded = getattr(self.teacher, "moment_recorded", None)
        if announce and recorded is not None and getattr(self.strategy, "may_query", True):
            recorded(snapshot)

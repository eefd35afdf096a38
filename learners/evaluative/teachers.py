"""Synthetic teachers for evaluative feedback: the SAC oracle and scripted noisy teachers.

Both implement :class:`learners.teacher.Teacher`. They set ``wants_snapshots = False``: they
judge from (s, a) and need no clip, so the learner records no env snapshots for them.
"""

from __future__ import annotations

import os
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from learners.teacher import (
    BAD,
    GOOD,
    NO_FEEDBACK,
    BuiltInTeacher,
    EvaluativeQuery,
    Segment,
    Teacher,
    TeacherError,
)

# the shipped oracles: package data of learners.evaluative (in the wheel as in the checkout)
ORACLE_DIR = Path(str(files("learners.evaluative") / "oracles"))
ORACLE_RULES = ("sign-safe", "authors")


class OracleMissingError(FileNotFoundError):
    """No trained oracle is shipped (or found) for a task."""


def alpha_schedule(step: int) -> float:
    """Threshold for positive feedback at learner step T (Table 4): 0.999 + 1e-8 T."""
    return 0.999 + 1e-8 * float(step)


def oracle_path(task: str, rules: str = "appendix") -> Path:
    """Where the shipped oracle of a task lives: ``learners/evaluative/oracles/<task>.zip``
    for the appendix rules, ``<task>.authors.zip`` for the oracle trained the authors' way
    on their task rules (``experiments.evaluative.oracle_training.AUTHORS_ORACLE_PRESETS``)."""
    return ORACLE_DIR / (f"{task}.zip" if rules == "appendix" else f"{task}.{rules}.zip")


class EFOracle(BuiltInTeacher):
    """The synthetic human of appendix section 2: a fully trained SAC judges each action.

    Two rules, Q* being the minimum of the oracle's twin critics and
    alpha = ``alpha_schedule(T)`` at the learner's step T:

    - ``sign-safe`` (the shipped default): +1 when
      Q*(s, a) >= Q*(s, a*) - (1 - alpha) |Q*(s, a*)| with a* the oracle's deterministic
      action, else -1. It equals appendix Eq. 1 (Q*(s, a) >= alpha Q*(s, a*)) when
      Q*(s, a*) >= 0; when Q*(s, a*) < 0, Eq. 1 only gets stricter (an action must beat
      a* itself), which this form avoids.
    - ``authors`` (their code): raw Eq. 1 with a strict ``<`` for -1, i.e. -1 when
      Q*(s, a) < alpha Q*(s, a*), and a* *sampled* from the oracle's stochastic policy (SB3's
      ``predict`` with deterministic=False). The sample is drawn from a generator seeded by
      (seed, T), so a run and its resumption see the same a*. Measured on 400 states their
      rule says +1 more often (DESIGN.md).

    model: a trained SB3 SAC whose observation and action spaces match the task's env.
    rule: ``sign-safe`` or ``authors``.
    seed: seeds the authors' rule's draws of a*.
    """

    wants_snapshots = False

    def __init__(self, model: Any, rule: str = "sign-safe", seed: int = 0) -> None:
        if rule not in ORACLE_RULES:
            raise ValueError(
                f"unknown oracle rule {rule!r}; choose one of {', '.join(ORACLE_RULES)}"
            )
        self.model = model
        self.rule = rule
        self.seed = int(seed)
        self.model.policy.set_training_mode(False)
        self._generator = th.Generator()

    @classmethod
    def load(cls, path: str | os.PathLike[str], rule: str = "sign-safe", seed: int = 0) -> EFOracle:
        """An oracle from an SB3 SAC zip."""
        from stable_baselines3 import SAC

        path = Path(path)
        if not path.exists():
            raise OracleMissingError(
                f"no oracle at {path}; train one with `dualguide train-oracle --task <task>`"
            )
        return cls(SAC.load(path, device="cpu"), rule=rule, seed=seed)

    @classmethod
    def for_task(cls, task: str, rule: str = "sign-safe", seed: int = 0) -> EFOracle:
        """The oracle shipped in the repository for a task."""
        return cls.load(oracle_path(task), rule=rule, seed=seed)

    def sampled_action(self, state: np.ndarray, step: int) -> th.Tensor:
        """a* drawn from the oracle's squashed Gaussian (scaled to [-1, 1]), seeded by step."""
        actor = self.model.policy.actor
        with th.no_grad():
            mean, log_std, _ = actor.get_action_dist_params(self._obs(state, 1))
            self._generator.manual_seed(self.seed * 1_000_003 + int(step))
            noise = th.randn(mean.shape, generator=self._generator)
            return th.tanh(mean + log_std.exp() * noise)

    def q_values(self, state: np.ndarray, env_actions: np.ndarray) -> np.ndarray:
        """Q*(s, a) (min of the twin critics) for several env-space actions in one state."""
        actions = self.model.policy.scale_action(np.asarray(env_actions, dtype=np.float32))
        with th.no_grad():
            return self._q(self._obs(state, len(actions)), th.as_tensor(actions)).numpy()

    def best_action(self, state: np.ndarray) -> np.ndarray:
        """a*: the oracle's deterministic action in env space."""
        with th.no_grad():
            scaled = self.model.policy.actor(self._obs(state, 1), deterministic=True)
        return self.model.policy.unscale_action(scaled.numpy()[0]).astype(np.float32)

    def _obs(self, state: np.ndarray, n: int) -> th.Tensor:
        return th.as_tensor(np.asarray(state, dtype=np.float32)).reshape(1, -1).expand(n, -1)

    def _q(self, obs: th.Tensor, scaled_actions: th.Tensor) -> th.Tensor:
        return th.cat(self.model.policy.critic(obs, scaled_actions), dim=1).min(dim=1).values

    def evaluate(self, query: EvaluativeQuery) -> int:
        """+1 if the action is close enough in Q* to the oracle's own, else -1 (the rule)."""
        policy = self.model.policy
        obs = self._obs(query.state, 1)
        with th.no_grad():
            if self.rule == "authors":
                a_star = self.sampled_action(query.state, query.step)
            else:
                a_star = policy.actor(obs, deterministic=True)  # already in [-1, 1]
            action = th.as_tensor(policy.scale_action(np.asarray(query.action, np.float32)))
            both = th.cat([action.reshape(1, -1).clamp(-1.0, 1.0), a_star], dim=0)
            q_a, q_star = self._q(obs.expand(2, -1), both).tolist()
        alpha = alpha_schedule(query.step)
        if self.rule == "authors":
            return BAD if q_a < alpha * q_star else GOOD
        return GOOD if q_a >= q_star - (1.0 - alpha) * abs(q_star) else BAD

    def compare(self, a: Segment, b: Segment) -> int:
        """Not answered: the EF oracle judges single actions (preferences have their own)."""
        raise TeacherError("EFOracle answers evaluative queries only; use a preference oracle")


class NoisyTeacher(BuiltInTeacher):
    """A scripted teacher that wraps another and errs like people do (B-Pref style).

    inner: the teacher whose answers are perturbed.
    mistake_prob: probability of flipping an answer (+1 <-> -1; first <-> second better).
    skip_prob: probability of answering 0 (no feedback) to an evaluative query; checked
        before the mistake, and a skipped answer is not flipped.
    seed: seeds the teacher's own generator.
    """

    def __init__(
        self, inner: Teacher, mistake_prob: float = 0.0, skip_prob: float = 0.0, seed: int = 0
    ) -> None:
        for name, p in (("mistake_prob", mistake_prob), ("skip_prob", skip_prob)):
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {p}")
        self.inner = inner
        self.mistake_prob = mistake_prob
        self.skip_prob = skip_prob
        self.rng = np.random.default_rng(seed)
        self.wants_snapshots = bool(getattr(inner, "wants_snapshots", True))

    def evaluate(self, query: EvaluativeQuery) -> int:
        """The inner answer, skipped with skip_prob, else flipped with mistake_prob."""
        answer = self.inner.evaluate(query)
        if self.rng.random() < self.skip_prob:
            return NO_FEEDBACK
        if answer != NO_FEEDBACK and self.rng.random() < self.mistake_prob:
            return -answer
        return answer

    def compare(self, a: Segment, b: Segment) -> int:
        """The inner preference, flipped with mistake_prob."""
        answer = self.inner.compare(a, b)
        if self.rng.random() < self.mistake_prob:
            return 1 - answer
        return answer

"""The evaluative learner the study server and ``simulate`` drive: build, learn, save, resume.

:class:`EvaluativeLearner` composes the task env, the :class:`FeedbackEnv` that asks the
teacher, a query strategy and :class:`HumanCriticSAC`. A checkpoint is one file holding
everything needed to continue exactly where training stopped: networks and optimisers, the
filled part of the replay buffer with its labels, the strategy's table, the counts, the env's
snapshot and every random generator, so that a worker restarted from it takes the same next
action as the one that wrote it.
"""

from __future__ import annotations

import copy
import os
import random
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import DummyVecEnv

from learners.evaluative.config import (
    PRESETS,
    EvaluativeConfig,
    check_algo,
    check_task,
    sac_kwargs,
)
from learners.evaluative.feedback_env import FeedbackEnv
from learners.evaluative.human_critic import FeedbackReplayBuffer, HumanCriticSAC
from learners.evaluative.strategies import DrefQuery, make_strategy
from learners.evaluative.tasks import is_success, make_env, scene_graph_fn, supports_snapshots
from learners.teacher import Teacher

# 2: Q's and H's twins are one stacked ensemble inside ``policy`` (HumanCriticSAC). Format-1
# checkpoints (separate SB3 critic modules and H optimiser) are refused: retrain.
CHECKPOINT_FORMAT = 2
Progress = Callable[[dict[str, Any]], None]


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be read or does not fit this code."""


class EvaluativeLearner:
    """SAC with a human critic that asks a teacher for good/bad feedback (EF-p%, DREF, SAC).

    task: ``lunar-lander``, ``reaching-sim`` or ``placing-sim``.
    algo: ``sac``, ``ef-<p>`` (``ef-100``, ``ef-1.6`` ...), ``ef-match`` (p from
        ``config.query_probability``) or ``dref``.
    teacher: answers queries (None only for ``sac``). If it has ``wants_snapshots = False``
        (synthetic teachers) no clip snapshots are recorded; otherwise they are, where the
        env supports ``snapshot()``.
    config: hyperparameters (default ``PRESETS[task]``).
    seed: seeds the env, SB3, torch, numpy and the strategy.
    """

    def __init__(
        self,
        task: str,
        algo: str,
        teacher: Teacher | None,
        config: EvaluativeConfig | None = None,
        seed: int = 0,
    ) -> None:
        self.task, self.algo, self.seed = check_task(task), check_algo(algo), int(seed)
        self.config = config if config is not None else PRESETS[task]
        th.set_num_threads(self.config.torch_threads)
        self.teacher = teacher
        base_env = make_env(
            task, seed=seed, rules=self.config.task_rules, scene_graph=self.config.scene_graph
        )
        wants_snapshots = bool(getattr(teacher, "wants_snapshots", True)) if teacher else False
        self.env = FeedbackEnv(
            base_env,
            task=task,
            teacher=teacher,
            strategy=make_strategy(algo, self.config, seed),
            scene_graph=scene_graph_fn(base_env),
            record_snapshots=wants_snapshots,
            abstract_state_after=self.config.dref_state == "after",
            reward_scale=self.config.reward_scale,
        )
        self.vec_env = DummyVecEnv([lambda: self.env])
        cfg = self.config
        self.model = HumanCriticSAC(
            "MlpPolicy",
            self.vec_env,
            ent_coef=cfg.ent_coef,
            replay_buffer_class=FeedbackReplayBuffer,
            lambda_h=cfg.lambda_h if self.env.strategy.may_query else 0.0,
            actor_objective=cfg.actor_objective,
            human_net_arch=list(cfg.human_net_arch) if cfg.human_net_arch else None,
            **sac_kwargs(cfg, seed),
        )
        # A silent logger of our own: SB3 would only make one inside learn(), and a resumed
        # learner may owe a gradient update before that.
        self.model.set_logger(Logger(folder=None, output_formats=[]))
        self.env.human_value = self.model.human_value
        self.model.step_hook = self._on_env_step
        self._progress: Progress | None = None
        self._in_step_hook = False
        self._pending_train = False
        self._eval_env: Any = None

    # -- training -------------------------------------------------------------------------
    @property
    def num_timesteps(self) -> int:
        """Environment steps trained so far."""
        return int(self.model.num_timesteps)

    def learn(self, total_steps: int | None = None, progress: Progress | None = None) -> None:
        """Train until ``total_steps`` env steps in all (a target, not an increment).

        A resumed learner called with the same target finishes the remainder. ``progress``
        is called after every env step (once its transition is stored) with a dict: step,
        episode, queries, no_feedback, feedback, episode_return (so far in this episode),
        last_episode_return, cumulative_reward, reward, queried, label, done. It may call
        :meth:`save`. A :class:`~learners.teacher.TeacherError` raised by the teacher leaves
        the learner mid-step: resume from the last checkpoint.
        """
        target = self.config.total_steps if total_steps is None else int(total_steps)
        if self._pending_train:
            self._pending_train = False
            self.model.train(self.model.gradient_steps, self.model.batch_size)
        remaining = target - self.num_timesteps
        if remaining <= 0:
            return
        self._progress = progress
        try:
            self.model.learn(remaining, reset_num_timesteps=False, log_interval=10**9)
        finally:
            self._progress = None

    def _on_env_step(self) -> None:
        if self._progress is None:
            return
        self._in_step_hook = True
        try:
            self._progress(self.progress_record())
        finally:
            self._in_step_hook = False

    def progress_record(self) -> dict[str, Any]:
        """The per-step record passed to ``progress``."""
        c, env = self.env.counts, self.env
        return {
            "step": c.steps,
            "episode": c.episodes,
            "queries": c.queries,
            "no_feedback": c.no_feedback,
            "feedback": c.feedback,
            "episode_return": c.episode_return,
            "last_episode_return": c.last_episode_return,
            "cumulative_reward": c.cumulative_reward,
            "reward": env.last_reward,
            "queried": env.last_queried,
            "label": env.last_label,
            "done": env.last_done,
            "success": env.last_success,
            "miss": env.last_miss,
        }

    def stats(self) -> dict[str, Any]:
        """Counts so far: steps, episodes, queries, feedback (+/-), no feedback, fractions."""
        c = self.env.counts
        stats: dict[str, Any] = {
            "task": self.task,
            "algo": self.algo,
            "seed": self.seed,
            "steps": c.steps,
            "episodes": c.episodes,
            "queries": c.queries,
            "feedback_count": c.feedback,
            "positive_feedback": c.positive,
            "negative_feedback": c.negative,
            "no_feedback_count": c.no_feedback,
            "feedback_fraction": c.queries / c.steps if c.steps else 0.0,
            "cumulative_reward": c.cumulative_reward,
            "last_episode_return": c.last_episode_return,
            "train_successes": c.train_successes,
            "train_misses": c.train_misses,
        }
        if isinstance(self.env.strategy, DrefQuery):
            stats["abstract_states_seen"] = len(self.env.strategy.index)
        return stats

    # -- acting and evaluating ------------------------------------------------------------
    def predict(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """The policy's env-space action for one observation."""
        action, _ = self.model.predict(obs, deterministic=deterministic)
        return np.asarray(action)

    def evaluate_policy(self, episodes: int = 10) -> tuple[float, float]:
        """Mean return and success rate of the deterministic policy on a separate env.

        Episodes are seeded 10_000 + seed + i; global RNG states are restored afterwards so
        that evaluating does not change how training continues.
        """
        saved = _global_rng_state()
        if self._eval_env is None:
            # A real task has one arm: evaluate on the training env (a second env would be
            # a second connection to the robot).
            from sim.catalog import task as catalog_task

            real = catalog_task(self.task).real
            self._eval_env = (
                self.env.unwrapped if real else make_env(self.task, rules=self.config.task_rules)
            )
        env = self._eval_env
        returns, successes = [], 0
        for i in range(int(episodes)):
            obs, _ = env.reset(seed=10_000 + self.seed + i)
            total, done, info = 0.0, False, {}
            while not done:
                obs, reward, terminated, truncated, info = env.step(self.predict(obs))
                total += float(reward)
                done = terminated or truncated
            returns.append(total)
            successes += int(is_success(self.task, info, total))
        _set_global_rng_state(saved)
        return float(np.mean(returns)), successes / max(int(episodes), 1)

    # -- checkpoints ----------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write a checkpoint (atomically: a crash mid-write keeps the previous one)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        state = self._state(in_step=self._in_step_hook)
        tmp = path.with_name(path.name + ".tmp")
        th.save(state, tmp)
        os.replace(tmp, path)
        return path

    def _state(self, in_step: bool, buffer: bool = True) -> dict[str, Any]:
        """Everything a checkpoint holds; ``in_step``: taken from inside a step's hook.

        The nets' tensors are the live ones (``th.save`` writes them at once); a state kept
        in memory is :meth:`capture`'s copy. ``buffer=False`` leaves the replay buffer out.
        """
        m = self.model
        return {
            "format": CHECKPOINT_FORMAT,
            "task": self.task,
            "algo": self.algo,
            "seed": self.seed,
            "config": self.config.to_dict(),
            "nets": {
                "policy": m.policy.state_dict(),
                # Q and H live in policy.critic; only an H of other layers sits apart.
                "human_critic": (
                    m.separate_human_critic.state_dict()
                    if m.separate_human_critic is not None
                    else None
                ),
                "actor_opt": m.actor.optimizer.state_dict(),
                "critic_opt": m.critic.optimizer.state_dict(),
                "log_ent_coef": getattr(m, "log_ent_coef", None),
                "ent_opt": m.ent_coef_optimizer.state_dict() if m.ent_coef_optimizer else None,
            },
            "sb3": {
                "num_timesteps": m.num_timesteps,
                "n_updates": m._n_updates,
                "episode_num": m._episode_num + int(in_step and self.env.last_done),
                "last_obs": m._last_obs,
                "last_original_obs": m._last_original_obs,
                "last_episode_starts": m._last_episode_starts,
                "progress_remaining": m._current_progress_remaining,
            },
            # Saved from inside a step: SB3 still owes that step's gradient update.
            "pending_train": in_step and m.num_timesteps > m.learning_starts,
            "buffer": m.replay_buffer.state_dict() if buffer else None,
            "wrapper": self.env.state_dict(),
            "env": _env_state(self.env.env),
            "rng": {
                **_global_rng_state(),
                "action_space": m.action_space.np_random.bit_generator.state,
            },
        }

    # -- look-ahead branches ---------------------------------------------------------------
    def keep_step_starts(self, on: bool = True) -> None:
        """Keep (``on``) a copy of the learner's state before every env step: :attr:`step_start`.

        Taken once the previous step's gradient steps are done and before the action is
        drawn, so the state a query was asked from (the replay buffer aside, which a step
        changes only after its query) is what :meth:`restore_step` needs to run that step
        again on another learner of the same task, algorithm and settings.
        """
        self.step_start: dict[str, Any] | None = None
        self.model.rollout_hook = self._keep_step_start if on else None

    def _keep_step_start(self) -> None:
        self.step_start = copy.deepcopy(self._state(in_step=False, buffer=False))

    def restore_step(self, start: dict[str, Any], buffer_of: EvaluativeLearner) -> None:
        """Become ``buffer_of`` as it was at ``start`` (its :attr:`step_start`), with its buffer.

        Called while ``buffer_of`` waits on the query of the step that followed ``start``:
        its replay buffer is then still the one that step will add to.
        """
        state = copy.deepcopy(start)  # (loading may keep references: each branch its own)
        state["buffer"] = buffer_of.model.replay_buffer.state_dict()  # (a copy)
        self._load_state(state)

    def _load_state(self, state: dict[str, Any]) -> None:
        m, nets = self.model, state["nets"]
        m.policy.load_state_dict(nets["policy"])
        if m.separate_human_critic is not None:
            m.separate_human_critic.load_state_dict(nets["human_critic"])
        m.actor.optimizer.load_state_dict(nets["actor_opt"])
        m.critic.optimizer.load_state_dict(nets["critic_opt"])
        if nets["log_ent_coef"] is not None:
            with th.no_grad():
                m.log_ent_coef.copy_(nets["log_ent_coef"])
        if nets["ent_opt"] is not None and m.ent_coef_optimizer is not None:
            m.ent_coef_optimizer.load_state_dict(nets["ent_opt"])
        sb3 = state["sb3"]
        m.num_timesteps = int(sb3["num_timesteps"])
        m._n_updates = int(sb3["n_updates"])
        m._episode_num = int(sb3["episode_num"])
        m._last_obs = sb3["last_obs"]
        m._last_original_obs = sb3["last_original_obs"]
        m._last_episode_starts = sb3["last_episode_starts"]
        m._current_progress_remaining = float(sb3["progress_remaining"])
        m.replay_buffer.load_state_dict(state["buffer"])
        self._pending_train = bool(state["pending_train"])
        restored_env = _restore_env(self.env.env, state["env"])
        self.env.load_state_dict(state["wrapper"])
        if not restored_env:
            # No snapshot support: the interrupted episode cannot be resumed; start a new one.
            m._last_obs = None
        self.vec_env._reset_seeds()
        _set_global_rng_state(state["rng"])
        m.action_space.np_random.bit_generator.state = state["rng"]["action_space"]


def _global_rng_state() -> dict[str, Any]:
    return {
        "torch": th.get_rng_state(),
        "numpy": np.random.get_state(),
        "python": random.getstate(),
    }


def _set_global_rng_state(state: dict[str, Any]) -> None:
    th.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


def _env_state(env: Any) -> dict[str, Any]:
    """The env's snapshot (sim interface), its RNGs and any TimeLimit step counters."""
    elapsed = []
    layer = env
    while layer is not None:
        elapsed.append(getattr(layer, "_elapsed_steps", None))
        layer = getattr(layer, "env", None)
    base = env.unwrapped
    return {
        "snapshot": base.snapshot() if supports_snapshots(env) else None,
        # (robosuite tasks) what makes a restored env step bit for bit as this one
        "exact": base.exact_state() if hasattr(base, "exact_state") else None,
        "generators": {
            name: value.bit_generator.state
            for name, value in vars(base).items()
            if isinstance(value, np.random.Generator)
        },
        "elapsed_steps": elapsed,
    }


def _restore_env(env: Any, state: dict[str, Any]) -> bool:
    base = env.unwrapped
    # Every numpy Generator the env holds (gymnasium's np_random, a task's episode-seed
    # stream...), so that resets after a restore draw what they would have drawn.
    for name, generator_state in state["generators"].items():
        generator = getattr(base, name, None)
        if not isinstance(generator, np.random.Generator):  # e.g. not created before a reset
            bit_generator = getattr(np.random, generator_state["bit_generator"])()
            generator = np.random.Generator(bit_generator)
            setattr(base, name, generator)
        generator.bit_generator.state = generator_state
    layer, i = env, 0
    while layer is not None and i < len(state["elapsed_steps"]):
        if state["elapsed_steps"][i] is not None:
            layer._elapsed_steps = state["elapsed_steps"][i]
        layer, i = getattr(layer, "env", None), i + 1
    if state["snapshot"] is None or not supports_snapshots(env):
        return False
    base.restore(state["snapshot"])
    if state.get("exact") is not None and hasattr(base, "load_exact_state"):
        base.load_exact_state(state["exact"])
    return True


#: A fresh learner: ``build_learner(task, algo, teacher, config=None, seed=0)`` (see
#: :class:`EvaluativeLearner`).
build_learner = EvaluativeLearner


def load_learner(path: str | os.PathLike[str], teacher: Teacher | None) -> EvaluativeLearner:
    """The learner saved at ``path``, ready to continue training with ``teacher``."""
    try:
        state = th.load(Path(path), weights_only=False)  # our own file: numpy arrays inside
    except (OSError, RuntimeError, EOFError) as exc:
        raise CheckpointError(f"cannot read checkpoint {path}: {exc}") from exc
    if state.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(
            f"checkpoint {path} has format {state.get('format')!r}; this code reads "
            f"{CHECKPOINT_FORMAT} (older checkpoints cannot be resumed: start the learner anew)"
        )
    config = EvaluativeConfig.from_dict(state["config"])
    learner = EvaluativeLearner(state["task"], state["algo"], teacher, config, state["seed"])
    learner._load_state(state)
    return learner

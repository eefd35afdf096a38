"""SAC with a human critic H(s, a): the base learner of EF and DREF (DESIGN.md).

:class:`HumanCriticSAC` extends stable-baselines3's SAC (pinned at 2.9.2) by overriding
``train()`` only, as the SB3 maintainers advise; the rollout loop stays SB3's. The feedback
label of each step travels from the env wrapper to the replay buffer through ``info``
(``info["feedback"]``, 0 where no query was made) and :class:`FeedbackReplayBuffer` stores
it beside the transition.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from torch import nn

from learners.evaluative.ensemble import EnsembleCritic, EnsembleError, sample_actions


class FeedbackReplayBuffer(ReplayBuffer):
    """SB3's replay buffer plus one feedback label per transition (+1, -1, 0 = none)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.n_envs != 1 or self.optimize_memory_usage:
            raise ValueError("FeedbackReplayBuffer supports one env without memory optimisation")
        self.feedback = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Store the transition and its label ``info["feedback"]`` (0 when absent)."""
        self.feedback[self.pos] = [float(info.get("feedback", 0.0)) for info in infos]
        super().add(obs, next_obs, action, reward, done, infos)

    def sample_with_feedback(self, batch_size: int) -> tuple[ReplayBufferSamples, th.Tensor]:
        """A minibatch (as SB3's ``sample``) and the feedback labels of its rows, shape (B, 1)."""
        upper_bound = self.buffer_size if self.full else self.pos
        batch_inds = np.random.randint(0, upper_bound, size=batch_size)
        samples = self._get_samples(batch_inds)
        labels = self.to_torch(self.feedback[batch_inds, 0].reshape(-1, 1))
        return samples, labels

    def filled(self) -> int:
        """Number of stored transitions."""
        return self.buffer_size if self.full else self.pos

    def state_dict(self) -> dict[str, Any]:
        """The stored part of the buffer (not the empty capacity), for checkpoints."""
        n = self.filled()
        arrays = {
            name: getattr(self, name)[:n].copy()
            for name in (
                "observations",
                "next_observations",
                "actions",
                "rewards",
                "dones",
                "timeouts",
                "feedback",
            )
        }
        return {"pos": self.pos, "full": self.full, "arrays": arrays}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`state_dict` (the capacity must be at least the stored size)."""
        for name, array in state["arrays"].items():
            getattr(self, name)[: len(array)] = array
        self.pos, self.full = int(state["pos"]), bool(state["full"])


class HumanCriticSAC(SAC):
    """SAC whose actor maximises (Q + lambda_h H) / (1 + lambda_h), H learned from feedback.

    lambda_h: human feedback loss weight (Table 4: 9, i.e. 0.1 Q + 0.9 H). With 0 at
        construction there is no human critic and ``train()`` is SB3's own SAC update.
    human_net_arch: hidden layers of H's twin networks (None: SAC's critic layers).
    actor_objective: ``min-of-mix`` (the authors' code): the actor maximises
        min_i(w_Q Q_i + w_H H_i) over the twin pairs (Q_1, H_1), (Q_2, H_2);
        ``mix-of-mins`` (this project's earlier rule): w_Q min_i Q_i + w_H min_i H_i.
        w_Q = 1 / (1 + lambda_h), w_H = lambda_h / (1 + lambda_h).
    step_hook: called after every environment step, once the transition is stored.
    rollout_hook: called before every environment step, once the previous step's gradient
        steps are done (the learner keeps its state there for look-ahead branches).
    gradient_hook: called after every gradient step of the human-critic update (a
        look-ahead branch hands control back there, so its pieces are one update long).
    All other parameters are SB3 SAC's (MlpPolicy on a flat Box observation, no gSDE).

    H is a twin network (two heads, as SAC's critic) regressed with MSE on the labels in the
    buffer, no bootstrapping and no target network; the actor uses the minimum of the twins,
    as for Q. The entropy term stays SAC's (its coefficient is auto-tuned, so the 0.1 scale
    on Q is compensated there). ``lambda_h`` may be changed after construction (it only
    weighs the actor's objective); whether H exists is fixed when the model is built.

    Speed (BENCHMARKS.md "Learner overhead"): with H, ``policy.critic`` is an
    :class:`~learners.evaluative.ensemble.EnsembleCritic` of four nets, Q's twin (heads 0, 1)
    and H's twin (heads 2, 3), and ``policy.critic_target`` a two-net ensemble of Q's
    target. Each is initialised from the SB3 heads SB3 would have built (copied weights),
    so the networks start as SB3's. One fused Adam steps Q's and H's stacked parameters
    (Adam is per element: the same as one Adam each), the actor gets a fused Adam too, the
    actor's pass through Q and H uses the critic weights as constants (SB3 computes those
    weight gradients and discards them at the next ``zero_grad``), and the target update
    is one ``_foreach_lerp_``. If ``human_net_arch`` differs from SAC's layers, H is a
    separate two-net ensemble (``separate_human_critic``) under the same optimiser.
    """

    def __init__(
        self,
        *args: Any,
        lambda_h: float = 9.0,
        human_net_arch: list[int] | None = None,
        actor_objective: str = "min-of-mix",
        **kwargs: Any,
    ) -> None:
        if actor_objective not in ("min-of-mix", "mix-of-mins"):
            raise ValueError(f"unknown actor_objective {actor_objective!r}")
        self.actor_objective = actor_objective
        self.lambda_h = float(lambda_h)
        self.human_net_arch = human_net_arch
        self.step_hook: Callable[[], None] | None = None
        self.rollout_hook: Callable[[], None] | None = None
        self.gradient_hook: Callable[[], None] | None = None
        self.separate_human_critic: EnsembleCritic | None = None
        kwargs.setdefault("replay_buffer_class", FeedbackReplayBuffer)
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        self.has_human_critic = self.lambda_h > 0.0
        if not self.has_human_critic:
            return  # plain SAC: SB3's networks and update, untouched
        if self.use_sde or not isinstance(self.observation_space, spaces.Box):
            raise ValueError("the human-critic learner needs a flat Box observation and no gSDE")
        policy = self.policy
        activation = policy.critic_kwargs.get("activation_fn", nn.ReLU)
        kwargs = dict(policy.critic_kwargs)
        if self.human_net_arch is not None:
            kwargs["net_arch"] = list(self.human_net_arch)
        kwargs = policy._update_features_extractor(kwargs, None)
        # SB3's own heads are built first (same initialisation and RNG draws as SB3 would
        # make), then stacked.
        human_heads = ContinuousCritic(**kwargs).q_networks
        q_heads = policy.critic.q_networks
        n_q = len(q_heads)
        try:
            critic = EnsembleCritic.from_mlps([*q_heads, *human_heads], activation)
        except EnsembleError:
            critic = EnsembleCritic.from_mlps(q_heads, activation)
            self.separate_human_critic = EnsembleCritic.from_mlps(human_heads, activation)
        target = EnsembleCritic.from_mlps(policy.critic_target.q_networks, activation)
        target.set_training_mode(False)
        policy.critic, policy.critic_target = critic, target
        self._create_aliases()
        params = list(critic.parameters())
        if self.separate_human_critic is not None:
            params += list(self.separate_human_critic.parameters())
        opt_kwargs = {**policy.optimizer_kwargs, "fused": True}
        critic.optimizer = policy.optimizer_class(params, lr=self.lr_schedule(1), **opt_kwargs)
        self.actor.optimizer = policy.optimizer_class(
            self.actor.parameters(), lr=self.lr_schedule(1), **opt_kwargs
        )
        # Views into the stacked tensors, made once: optimiser steps and load_state_dict
        # write in place, so they stay valid (build the model on its final device).
        self._q_params = critic.net_parameters(slice(0, n_q))
        self._target_params = target.net_parameters(slice(None))
        # No dropout or batch norm in these nets: train/eval mode changes nothing.
        self._mode_matters = any(
            isinstance(m, (nn.Dropout, nn.modules.batchnorm._BatchNorm)) for m in policy.modules()
        )

    @property
    def uses_human_critic(self) -> bool:
        """Whether H is trained and enters the actor loss."""
        return self.has_human_critic

    def q_and_h(
        self, obs: th.Tensor, actions: th.Tensor, detach_weights: bool = False
    ) -> tuple[th.Tensor, th.Tensor]:
        """Q's twin and H's twin values at (obs, scaled actions), each ``[2, B, 1]``."""
        if not self.has_human_critic:
            raise RuntimeError("this model has no human critic (built with lambda_h = 0)")
        values = self.critic(obs, actions, detach_weights)
        if self.separate_human_critic is None:
            n_q = len(self._q_params[0])
            return values[:n_q], values[n_q:]
        return values, self.separate_human_critic(obs, actions, detach_weights)

    def human_value(self, obs: np.ndarray, env_action: np.ndarray) -> float:
        """H(s, a) (min of the twins) for one env-space action, without gradient (0 if no H)."""
        if not self.has_human_critic:
            return 0.0
        action = self.policy.scale_action(np.asarray(env_action, dtype=np.float32))
        with th.inference_mode():
            obs_t = th.as_tensor(np.asarray(obs, dtype=np.float32).reshape(1, -1))
            act_t = th.as_tensor(np.asarray(action, dtype=np.float32).reshape(1, -1))
            _, values = self.q_and_h(obs_t.to(self.device), act_t.to(self.device))
        return float(values.min())

    def collect_rollouts(self, *args: Any, **kwargs: Any) -> Any:
        if self.rollout_hook is not None:
            self.rollout_hook()
        return super().collect_rollouts(*args, **kwargs)

    def _on_step(self) -> None:
        super()._on_step()
        if self.step_hook is not None:
            self.step_hook()

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SB3 SAC's update plus H's regression and the mixed actor objective.

        Without a human critic this is SB3's ``SAC.train``. With one, the same update in
        the same order as SB3's (entropy coefficient, critics, actor, target), Q's and H's
        losses summed into one backward pass (their parameters are disjoint: each gets
        only its own gradient).
        """
        if not self.has_human_critic:
            super().train(gradient_steps, batch_size)
            return
        if self._mode_matters:
            self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers += [self.ent_coef_optimizer]
        self._update_learning_rate(optimizers)

        weight_q = 1.0 / (1.0 + self.lambda_h)
        weight_h = self.lambda_h / (1.0 + self.lambda_h)
        losses = []  # per step: ent_coef, actor, critic, human, ent_coef_loss (tensors)
        assert isinstance(self.replay_buffer, FeedbackReplayBuffer)
        actor, critic = self.actor, self.critic

        for gradient_step in range(gradient_steps):
            replay_data, labels = self.replay_buffer.sample_with_feedback(batch_size)
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            obs = replay_data.observations
            actions_pi, log_prob = sample_actions(actor, obs)

            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                ent_coef = th.exp(self.log_ent_coef.detach())
                ent_coef_loss = -(
                    self.log_ent_coef * (log_prob + self.target_entropy).detach()
                ).mean()
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()
            else:
                ent_coef, ent_coef_loss = self.ent_coef_tensor, None

            with th.no_grad():
                next_actions, next_log_prob = sample_actions(actor, replay_data.next_observations)
                next_q = self.critic_target(replay_data.next_observations, next_actions)
                next_q = next_q.min(dim=0).values - ent_coef * next_log_prob
                target_q = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q

            q, h = self.q_and_h(obs, replay_data.actions)
            critic_loss = 0.5 * (q - target_q).square().mean(dim=(1, 2)).sum()
            human_loss = 0.5 * (h - labels).square().mean(dim=(1, 2)).sum()
            critic.optimizer.zero_grad()
            (critic_loss + human_loss).backward()
            critic.optimizer.step()

            q_pi, h_pi = self.q_and_h(obs, actions_pi, detach_weights=True)
            if self.actor_objective == "min-of-mix":
                objective = (weight_q * q_pi + weight_h * h_pi).min(dim=0).values
            else:
                objective = weight_q * q_pi.min(dim=0).values + weight_h * h_pi.min(dim=0).values
            actor_loss = (ent_coef * log_prob - objective).mean()
            actor.optimizer.zero_grad()
            actor_loss.backward()
            actor.optimizer.step()

            if gradient_step % self.target_update_interval == 0:
                with th.no_grad():
                    th._foreach_lerp_(self._target_params, self._q_params, self.tau)
            losses.append((ent_coef, actor_loss, critic_loss, human_loss, ent_coef_loss))
            if self.gradient_hook is not None:
                self.gradient_hook()

        self._n_updates += gradient_steps
        self._record_losses(losses)

    def _record_losses(self, losses: list[tuple[th.Tensor | None, ...]]) -> None:
        """SB3's train/* logger records (means over this call's gradient steps)."""
        names = ("ent_coef", "actor_loss", "critic_loss", "human_critic_loss", "ent_coef_loss")
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        with th.no_grad():
            for name, values in zip(names, zip(*losses, strict=True), strict=True):
                if values[0] is not None:
                    self.logger.record(f"train/{name}", float(th.stack(values).mean()))

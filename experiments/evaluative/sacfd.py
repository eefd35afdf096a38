"""SAC from demonstrations (SACfD): the Placing-Sim oracle's learner.

Nair et al. 2018, "Overcoming exploration in reinforcement learning with demonstrations",
applied to SB3's SAC (their DDPG rules carried over to SAC's actor):

- the demonstrations live in a separate buffer (``demo_buffer``) and every minibatch holds a
  fixed share ``demo_share`` of demo transitions for the whole training (the rest from
  SAC's own replay buffer), so fresh online data never swamps them;
- the actor's loss adds a behaviour-cloning term on the demo samples,
  ``bc_weight`` x mean(1[Q(s, a_demo) > Q(s, pi(s))] ||pi(s) - a_demo||^2), with pi(s) the
  deterministic (squashed mean) action and Q the minimum of the twin critics: the
  *Q-filter* switches the term off wherever the critic already rates the policy's own
  action above the demonstrator's (``q_filter``; the Placing oracle turns it off, see
  ``placing_oracle.PlacingSACfD``);
- ``pretrain`` runs gradient steps on the demo buffer alone before any env step (unfiltered
  behaviour cloning of the actor first, then the full SACfD update with critics), so online
  training starts from the demonstrator's behaviour instead of a random policy (Nair et al.
  do not pretrain; departure, stated).

The critics are SAC's, trained on the same mixed batches, so the shipped model's critic is
the Q*(s, a) the EF oracle rule reads. The demo buffer is not saved in the zip: a saved
SACfD loads as a plain ``stable_baselines3.SAC``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.utils import polyak_update


class DemoBufferError(RuntimeError):
    """SACfD was asked to train before demonstrations were given (``set_demos``)."""


def concat_samples(a: ReplayBufferSamples, b: ReplayBufferSamples) -> ReplayBufferSamples:
    """One minibatch from two (rows of ``a`` first)."""
    fields = []
    for x, y in zip(a, b, strict=True):
        fields.append(None if x is None or y is None else th.cat([x, y], dim=0))
    return ReplayBufferSamples(*fields)


class SACfD(SAC):
    """SB3 SAC whose batches always hold demo transitions, with a Q-filtered BC actor term.

    demo_share: fraction of every minibatch drawn from ``demo_buffer`` (0 = plain SAC).
    bc_weight: weight of the Q-filtered behaviour-cloning term in the actor's loss.
    q_filter: False applies behaviour cloning on every demo sample (no filter).
    """

    def __init__(
        self,
        *args: Any,
        demo_share: float = 0.25,
        bc_weight: float = 1.0,
        q_filter: bool = True,
        **kwargs: Any,
    ) -> None:
        self.demo_share = float(demo_share)
        self.bc_weight = float(bc_weight)
        self.q_filter = bool(q_filter)
        self.demo_buffer: ReplayBuffer | None = None
        self.actor_frozen = False  # pretrain(): critic updates only
        self.last_bc: dict[str, float] = {}
        super().__init__(*args, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "demo_buffer", "last_bc", "actor_frozen"]

    def set_demos(self, buffer: ReplayBuffer) -> None:
        """Use ``buffer`` (demonstrator transitions) as the demo buffer."""
        if buffer.size() == 0:
            raise DemoBufferError("the demo buffer is empty: add demonstrations first")
        self.demo_buffer = buffer

    def demo_rows(self, batch_size: int) -> int:
        """How many rows of a minibatch of ``batch_size`` come from the demo buffer."""
        if self.demo_buffer is None or self.demo_share <= 0.0:
            return 0
        if self.replay_buffer is None or self.replay_buffer.size() == 0:
            return batch_size
        return max(1, min(batch_size, round(self.demo_share * batch_size)))

    def sample_batch(self, batch_size: int) -> tuple[ReplayBufferSamples, int]:
        """A minibatch whose first ``demo_rows`` rows are demo transitions; and that count."""
        n_demo = self.demo_rows(batch_size)
        n_online = batch_size - n_demo
        parts = []
        if n_demo:
            parts.append(self.demo_buffer.sample(n_demo, env=self._vec_normalize_env))
        if n_online:
            parts.append(self.replay_buffer.sample(n_online, env=self._vec_normalize_env))
        batch = parts[0] if len(parts) == 1 else concat_samples(parts[0], parts[1])
        return batch, n_demo

    def bc_loss(self, observations: th.Tensor, demo_actions: th.Tensor) -> tuple[th.Tensor, float]:
        """Q-filtered BC loss on demo rows and the share of rows the filter kept."""
        mean_actions = self.actor(observations, deterministic=True)
        if self.q_filter:
            with th.no_grad():
                q_demo = th.min(th.cat(self.critic(observations, demo_actions), dim=1), dim=1)[0]
                q_pi = th.min(th.cat(self.critic(observations, mean_actions), dim=1), dim=1)[0]
                mask = (q_demo > q_pi).float()
        else:
            mask = th.ones(observations.shape[0])
        err = ((mean_actions - demo_actions) ** 2).sum(dim=1)
        return (mask * err).mean(), float(mask.mean())

    def bc_pretrain_loss(self, observations: th.Tensor, demo_actions: th.Tensor) -> th.Tensor:
        """Behaviour-cloning loss of pretraining: squared error of the deterministic action,
        plus the demo actions' negative log-likelihood through the log-std head only (the
        mean held), so the actor's spread also starts at the demonstrator's."""
        mean_actions, log_std, kwargs = self.actor.get_action_dist_params(observations)
        dist = self.actor.action_dist.proba_distribution(mean_actions.detach(), log_std, **kwargs)
        nll = -dist.log_prob(demo_actions.clamp(-0.999, 0.999)).mean()
        mse = ((th.tanh(mean_actions) - demo_actions) ** 2).sum(dim=1).mean()
        return mse + 0.01 * nll

    def pretrain(self, bc_steps: int, critic_steps: int, batch_size: int | None = None) -> None:
        """Gradient steps on the demo buffer alone, before any env step.

        First ``bc_steps`` of behaviour cloning (``bc_pretrain_loss``), then ``critic_steps``
        of SAC's critic update with the actor held (policy evaluation of the cloned actor:
        an untrained critic's gradient would otherwise pull the actor off the demos).
        """
        if self.demo_buffer is None:
            raise DemoBufferError("call set_demos() before pretrain()")
        batch_size = batch_size or self.batch_size
        if getattr(self, "_logger", None) is None:  # learn() has not set one up yet
            self.set_logger(Logger(folder=None, output_formats=[]))
        self.policy.set_training_mode(True)
        for _ in range(bc_steps):
            demo = self.demo_buffer.sample(batch_size)
            loss = self.bc_pretrain_loss(demo.observations, demo.actions)
            self.actor.optimizer.zero_grad()
            loss.backward()
            self.actor.optimizer.step()
        saved, self.replay_buffer = self.replay_buffer, None
        self.actor_frozen = True
        try:
            if critic_steps:
                self.train(critic_steps, batch_size)
        finally:
            self.replay_buffer, self.actor_frozen = saved, False

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SAC's update on mixed batches, the actor's loss plus the Q-filtered BC term."""
        if self.demo_buffer is None and self.demo_share > 0.0:
            raise DemoBufferError("SACfD needs set_demos() before training")
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers += [self.ent_coef_optimizer]
        self._update_learning_rate(optimizers)
        actor_losses, critic_losses, bc_losses, kept, ent_coefs = [], [], [], [], []
        for gradient_step in range(gradient_steps):
            data, n_demo = self.sample_batch(batch_size)
            discounts = data.discounts if data.discounts is not None else self.gamma
            actions_pi, log_prob = self.actor.action_log_prob(data.observations)
            log_prob = log_prob.reshape(-1, 1)
            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                ent_coef = th.exp(self.log_ent_coef.detach())
            else:
                ent_coef = self.ent_coef_tensor
            if self.ent_coef_optimizer is not None and not self.actor_frozen:
                ent_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
                self.ent_coef_optimizer.zero_grad()
                ent_loss.backward()
                self.ent_coef_optimizer.step()
            ent_coefs.append(float(ent_coef))
            with th.no_grad():
                next_actions, next_log_prob = self.actor.action_log_prob(data.next_observations)
                next_q = th.cat(self.critic_target(data.next_observations, next_actions), dim=1)
                next_q = th.min(next_q, dim=1, keepdim=True)[0]
                next_q = next_q - ent_coef * next_log_prob.reshape(-1, 1)
                target_q = data.rewards + (1 - data.dones) * discounts * next_q
            current_q = self.critic(data.observations, data.actions)
            critic_loss = 0.5 * sum(F.mse_loss(q, target_q) for q in current_q)
            critic_losses.append(critic_loss.item())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            if self.actor_frozen:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                continue
            q_pi = th.cat(self.critic(data.observations, actions_pi), dim=1)
            actor_loss = (ent_coef * log_prob - th.min(q_pi, dim=1, keepdim=True)[0]).mean()
            if n_demo and self.bc_weight > 0.0:
                bc, share = self.bc_loss(data.observations[:n_demo], data.actions[:n_demo])
                actor_loss = actor_loss + self.bc_weight * bc
                bc_losses.append(bc.item())
                kept.append(share)
            actor_losses.append(actor_loss.item())
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()
            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
        self._n_updates += gradient_steps
        self.last_bc = {
            "bc_loss": float(np.mean(bc_losses)) if bc_losses else 0.0,
            "q_filter_kept": float(np.mean(kept)) if kept else 0.0,
        }
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", float(np.mean(ent_coefs)))
        if actor_losses:  # none while the actor is held (pretrain)
            self.logger.record("train/actor_loss", float(np.mean(actor_losses)))
        self.logger.record("train/critic_loss", float(np.mean(critic_losses)))
        self.logger.record("train/bc_loss", self.last_bc["bc_loss"])
        self.logger.record("train/q_filter_kept", self.last_bc["q_filter_kept"])

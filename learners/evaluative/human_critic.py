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
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F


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

    lambda_h: human feedback loss weight (Table 4: 9, i.e. 0.1 Q + 0.9 H). With 0 the
        human critic is neither trained nor used: plain SAC.
    human_net_arch: hidden layers of H's twin networks.
    step_hook: called after every environment step, once the transition is stored.
    All other parameters are SB3 SAC's.

    H is a twin network (two heads, as SAC's critic) regressed with MSE on the labels in the
    buffer; the actor uses the minimum of the twins, as for Q. The entropy term stays SAC's
    (its coefficient is auto-tuned, so the 0.1 scale on Q is compensated there).
    """

    def __init__(
        self,
        *args: Any,
        lambda_h: float = 9.0,
        human_net_arch: list[int] | None = None,
        **kwargs: Any,
    ) -> None:
        self.lambda_h = float(lambda_h)
        self.human_net_arch = human_net_arch
        self.step_hook: Callable[[], None] | None = None
        kwargs.setdefault("replay_buffer_class", FeedbackReplayBuffer)
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        kwargs = dict(self.policy.critic_kwargs)
        if self.human_net_arch is not None:
            kwargs["net_arch"] = list(self.human_net_arch)
        kwargs = self.policy._update_features_extractor(kwargs, None)
        self.human_critic = ContinuousCritic(**kwargs).to(self.device)
        # foreach: one fused update over H's tensors instead of a Python loop per tensor
        # (H is what this learner adds per gradient step; SAC's own optimisers stay SB3's).
        self.human_critic.optimizer = self.policy.optimizer_class(
            self.human_critic.parameters(),
            lr=self.lr_schedule(1),
            **{"foreach": True, **self.policy.optimizer_kwargs},
        )
        self.human_critic.set_training_mode(True)  # no dropout / batch norm: set once

    @property
    def uses_human_critic(self) -> bool:
        """Whether H is trained and enters the actor loss."""
        return self.lambda_h > 0.0

    def human_value(self, obs: np.ndarray, env_action: np.ndarray) -> float:
        """H(s, a) (min of the twins) for one env-space action, without gradient."""
        action = self.policy.scale_action(np.asarray(env_action, dtype=np.float32))
        with th.no_grad():
            obs_t = th.as_tensor(np.asarray(obs, dtype=np.float32)[None], device=self.device)
            act_t = th.as_tensor(np.asarray(action, dtype=np.float32)[None], device=self.device)
            values = th.cat(self.human_critic(obs_t, act_t), dim=1)
        return float(values.min())

    def _on_step(self) -> None:
        super()._on_step()
        if self.step_hook is not None:
            self.step_hook()

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SB3 SAC's update plus H's regression and the mixed actor objective."""
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer, self.human_critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers += [self.ent_coef_optimizer]
        self._update_learning_rate(optimizers)

        weight_q = 1.0 / (1.0 + self.lambda_h)
        weight_h = self.lambda_h / (1.0 + self.lambda_h)
        ent_coef_losses, ent_coefs = [], []
        actor_losses, critic_losses, human_losses = [], [], []
        assert isinstance(self.replay_buffer, FeedbackReplayBuffer)

        for gradient_step in range(gradient_steps):
            replay_data, labels = self.replay_buffer.sample_with_feedback(batch_size)
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            if self.use_sde:
                self.actor.reset_noise()

            actions_pi, log_prob = self.actor.action_log_prob(replay_data.observations)
            log_prob = log_prob.reshape(-1, 1)

            ent_coef_loss = None
            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                ent_coef = th.exp(self.log_ent_coef.detach())
                ent_coef_loss = -(
                    self.log_ent_coef * (log_prob + self.target_entropy).detach()
                ).mean()
                ent_coef_losses.append(ent_coef_loss.item())
            else:
                ent_coef = self.ent_coef_tensor
            ent_coefs.append(ent_coef.item())
            if ent_coef_loss is not None and self.ent_coef_optimizer is not None:
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()

            with th.no_grad():
                next_actions, next_log_prob = self.actor.action_log_prob(
                    replay_data.next_observations
                )
                next_q = th.cat(
                    self.critic_target(replay_data.next_observations, next_actions), dim=1
                )
                next_q, _ = th.min(next_q, dim=1, keepdim=True)
                next_q = next_q - ent_coef * next_log_prob.reshape(-1, 1)
                target_q = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q

            current_q = self.critic(replay_data.observations, replay_data.actions)
            critic_loss = 0.5 * sum(F.mse_loss(q, target_q) for q in current_q)
            assert isinstance(critic_loss, th.Tensor)
            critic_losses.append(critic_loss.item())
            self.critic.optimizer.zero_grad()
            if self.uses_human_critic:
                # H's regression on the stored labels; its parameters are disjoint from Q's,
                # so one backward pass of the summed losses gives each its own gradient.
                self.human_critic.optimizer.zero_grad()
                human_loss = self._human_critic_loss(replay_data, labels)
                human_losses.append(human_loss.item())
                (critic_loss + human_loss).backward()
                self.human_critic.optimizer.step()
            else:
                critic_loss.backward()
            self.critic.optimizer.step()

            q_pi = th.cat(self.critic(replay_data.observations, actions_pi), dim=1)
            min_q_pi, _ = th.min(q_pi, dim=1, keepdim=True)
            objective = min_q_pi
            if self.uses_human_critic:
                h_pi = th.cat(self.human_critic(replay_data.observations, actions_pi), dim=1)
                min_h_pi, _ = th.min(h_pi, dim=1, keepdim=True)
                objective = weight_q * min_q_pi + weight_h * min_h_pi
            actor_loss = (ent_coef * log_prob - objective).mean()
            actor_losses.append(actor_loss.item())
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()

            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", np.mean(ent_coefs))
        self.logger.record("train/actor_loss", np.mean(actor_losses))
        self.logger.record("train/critic_loss", np.mean(critic_losses))
        if human_losses:
            self.logger.record("train/human_critic_loss", np.mean(human_losses))
        if ent_coef_losses:
            self.logger.record("train/ent_coef_loss", np.mean(ent_coef_losses))

    def _human_critic_loss(self, replay_data: ReplayBufferSamples, labels: th.Tensor) -> th.Tensor:
        """MSE of both H heads against the feedback labels (0 where no query was made)."""
        current_h = self.human_critic(replay_data.observations, replay_data.actions)
        human_loss = 0.5 * sum(F.mse_loss(h, labels) for h in current_h)
        assert isinstance(human_loss, th.Tensor)
        return human_loss

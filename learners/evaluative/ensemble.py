"""Batched critics for the human-critic learner: n MLPs on one input as one network.

:class:`EnsembleCritic` holds n critics f_i(s, a) with the same hidden layers as stacked
weights (layer l: ``[n, in, out]``) and evaluates all of them with one ``baddbmm`` per layer
on the shared input ``cat(s, a)``. :class:`~learners.evaluative.human_critic.HumanCriticSAC`
keeps SAC's twin Q and the human critic's twin H in one 4-net ensemble, so the critic
update and the actor's pass through Q and H are single batched calls. Each net's
parameters are slices of the stacked tensors and receive only their own net's gradient:
the nets stay independent, exactly as separate modules would be.

:func:`sample_actions` is SB3's squashed-Gaussian ``Actor.action_log_prob`` written out
without ``torch.distributions`` objects (same formula, same noise draw, fewer calls).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch as th
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN, Actor
from torch import nn
from torch.nn import functional as F

_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)
_SQUASH_EPSILON = 1e-6  # SB3's SquashedDiagGaussianDistribution epsilon


class EnsembleError(ValueError):
    """Networks that cannot be stacked into one ensemble (different shapes or layers)."""


class EnsembleCritic(nn.Module):
    """n critic MLPs f_i(s, a) -> R with equal layer sizes, evaluated as one batched net.

    n_nets: how many critics. in_dim: size of cat(s, a). net_arch: hidden layer sizes.
    activation_fn: the hidden activation (SB3's default for SAC: ReLU).

    ``forward`` returns all nets' values as one tensor of shape ``[n, B, 1]``. Build it with
    :meth:`from_mlps` from SB3 critic heads to keep SB3's initialisation (PyTorch's default
    ``nn.Linear`` init; SAC's critics are not orthogonally initialised).
    """

    def __init__(
        self,
        n_nets: int,
        in_dim: int,
        net_arch: Sequence[int],
        activation_fn: type[nn.Module] = nn.ReLU,
    ) -> None:
        super().__init__()
        dims = [int(in_dim), *(int(h) for h in net_arch), 1]
        self.n_nets = int(n_nets)
        self.net_arch = tuple(dims[1:-1])
        self.weights = nn.ParameterList(
            nn.Parameter(th.empty(self.n_nets, d_in, d_out))
            for d_in, d_out in zip(dims, dims[1:], strict=False)
        )
        self.biases = nn.ParameterList(
            nn.Parameter(th.empty(self.n_nets, 1, d_out)) for d_out in dims[1:]
        )
        self.activation = activation_fn()
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """PyTorch's ``nn.Linear`` initialisation, independently for every net and layer."""
        with th.no_grad():
            for weight, bias in zip(self.weights, self.biases, strict=True):
                bound = 1.0 / math.sqrt(weight.shape[1])  # 1 / sqrt(fan_in)
                weight.uniform_(-bound, bound)
                bias.uniform_(-bound, bound)

    @classmethod
    def from_mlps(
        cls, mlps: Sequence[nn.Sequential], activation_fn: type[nn.Module] = nn.ReLU
    ) -> EnsembleCritic:
        """An ensemble holding copies of the given MLPs' weights (SB3 ``q_networks`` heads)."""
        layer_lists = [[m for m in mlp if isinstance(m, nn.Linear)] for mlp in mlps]
        shapes = {tuple(tuple(layer.weight.shape) for layer in layers) for layers in layer_lists}
        if len(shapes) != 1:
            raise EnsembleError(f"cannot stack critics with different layer shapes: {shapes}")
        first = layer_lists[0]
        ensemble = cls(
            len(mlps),
            first[0].in_features,
            [layer.out_features for layer in first[:-1]],
            activation_fn,
        )
        with th.no_grad():
            for i, layers in enumerate(layer_lists):
                for weight, bias, layer in zip(
                    ensemble.weights, ensemble.biases, layers, strict=True
                ):
                    weight[i].copy_(layer.weight.T)  # nn.Linear stores [out, in]
                    bias[i, 0].copy_(layer.bias)
        return ensemble.to(first[0].weight.device)

    def forward(
        self, obs: th.Tensor, actions: th.Tensor, detach_weights: bool = False
    ) -> th.Tensor:
        """Values of all nets for one batch, shape ``[n, B, 1]``.

        obs: ``[B, obs_dim]`` (flat, float). actions: ``[B, act_dim]``, scaled as SB3's.
        detach_weights: use the weights as constants (gradients reach the inputs only), for
            passes whose weight gradients would be thrown away, like the actor's loss.
        """
        x = th.cat([obs, actions], dim=1)
        h = x.unsqueeze(0).expand(self.n_nets, *x.shape)
        last = len(self.weights) - 1
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            if detach_weights:
                weight, bias = weight.detach(), bias.detach()
            h = th.baddbmm(bias, h, weight)
            if i < last:
                h = self.activation(h)
        return h

    def net_parameters(self, nets: slice) -> list[th.Tensor]:
        """Views of the parameters of some of the nets (for a target's polyak update)."""
        return [p[nets] for p in (*self.weights, *self.biases)]

    def set_training_mode(self, mode: bool) -> None:
        """SB3's policy calls this on its critic (no dropout or batch norm here)."""
        self.train(mode)


def sample_actions(actor: Actor, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """SB3's ``actor.action_log_prob(obs)`` for a flat-observation, non-gSDE SAC actor.

    The same squashed Gaussian: mean and clamped log-std from the actor's layers, a
    reparametrised sample ``mean + std * eps`` (``eps`` drawn as ``torch.distributions.Normal``
    draws it), ``tanh`` squashing and the log-probability with SB3's tanh correction
    (epsilon 1e-6). Returns actions ``[B, act_dim]`` and log-probabilities ``[B, 1]``.
    The Gaussian term is written with ``eps`` directly: ``(g - mean) / std = eps``.
    """
    h = obs
    for module in actor.latent_pi:
        h = F.linear(h, module.weight, module.bias) if isinstance(module, nn.Linear) else module(h)
    mean = F.linear(h, actor.mu.weight, actor.mu.bias)
    log_std = th.clamp(
        F.linear(h, actor.log_std.weight, actor.log_std.bias), LOG_STD_MIN, LOG_STD_MAX
    )
    eps = th.empty_like(mean).normal_()
    actions = th.tanh(mean + eps * log_std.exp())
    log_prob = (-0.5 * eps.square() - log_std).sum(dim=1, keepdim=True)
    log_prob = log_prob - th.log(1 - actions.square() + _SQUASH_EPSILON).sum(dim=1, keepdim=True)
    return actions, log_prob - _HALF_LOG_2PI * mean.shape[1]

"""The batched critic of the human-critic learner: the same values and gradients as separate
networks, independent heads, SB3's actor sampling, and one train step equal to the plain
(per-network, SB3-module) form of the same update. Real Lunar-Lander env, tiny nets."""

import copy

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.torch_layers import create_mlp
from torch import nn
from torch.nn import functional as F

from learners.evaluative import PRESETS, build_learner
from learners.evaluative.config import sac_kwargs
from learners.evaluative.ensemble import EnsembleCritic, EnsembleError, sample_actions
from learners.evaluative.tasks import make_env
from tests.bench_modules import bench_learners

TINY = PRESETS["lunar-lander"].replace(
    net_arch=(32, 32), batch_size=32, gradient_steps=1, buffer_size=5_000, learning_starts=100
)
OBS, ACT = 8, 2


def _heads(n: int, seed: int = 0) -> list[nn.Sequential]:
    th.manual_seed(seed)
    return [nn.Sequential(*create_mlp(OBS + ACT, 1, [16, 12])) for _ in range(n)]


def _batch(seed: int = 1, size: int = 20) -> tuple[th.Tensor, th.Tensor]:
    g = th.Generator().manual_seed(seed)
    return th.randn(size, OBS, generator=g), th.rand(size, ACT, generator=g) * 2 - 1


def test_batched_values_equal_each_net_evaluated_on_its_own():
    heads = _heads(4)
    ensemble = EnsembleCritic.from_mlps(heads)
    obs, act = _batch()
    batched = ensemble(obs, act)
    assert batched.shape == (4, 20, 1)
    x = th.cat([obs, act], dim=1)
    for i, head in enumerate(heads):
        th.testing.assert_close(batched[i], head(x), rtol=1e-5, atol=1e-6)
        # ... and the stacked weights evaluated net by net, in a plain loop
        h = x
        for layer, (w, b) in enumerate(zip(ensemble.weights, ensemble.biases, strict=True)):
            h = F.linear(h, w[i].T, b[i, 0])
            h = th.relu(h) if layer < len(ensemble.weights) - 1 else h
        th.testing.assert_close(batched[i], h, rtol=1e-5, atol=1e-6)


def test_each_head_gets_only_its_own_gradient_equal_to_a_separate_nets():
    heads = _heads(4)
    ensemble = EnsembleCritic.from_mlps(heads)
    obs, act = _batch()
    target_q, labels = th.randn(20, 1), th.sign(th.randn(20, 1))
    # The learner's summed loss: Q heads (0, 1) against TD targets, H heads (2, 3) on labels.
    values = ensemble(obs, act)
    loss = 0.5 * (values[:2] - target_q).square().mean(dim=(1, 2)).sum()
    loss = loss + 0.5 * (values[2:] - labels).square().mean(dim=(1, 2)).sum()
    loss.backward()
    x = th.cat([obs, act], dim=1)
    for i, head in enumerate(heads):
        target = target_q if i < 2 else labels
        (0.5 * F.mse_loss(head(x), target)).backward()
        linears = [m for m in head if isinstance(m, nn.Linear)]
        for w, b, lin in zip(ensemble.weights, ensemble.biases, linears, strict=True):
            th.testing.assert_close(w.grad[i], lin.weight.grad.T, rtol=1e-4, atol=1e-6)
            th.testing.assert_close(b.grad[i, 0], lin.bias.grad, rtol=1e-4, atol=1e-6)
    # A loss on H's first head alone moves no other head.
    ensemble.zero_grad()
    ensemble(obs, act)[2].square().mean().backward()
    for w in ensemble.weights:
        assert w.grad[2].abs().sum() > 0
        assert w.grad[[0, 1, 3]].abs().sum() == 0


def test_detached_weights_pass_gradient_to_the_actions_only():
    ensemble = EnsembleCritic.from_mlps(_heads(4))
    obs, act = _batch()
    act_a = act.clone().requires_grad_(True)
    ensemble(obs, act_a).sum().backward()
    act_b = act.clone().requires_grad_(True)
    ensemble.zero_grad()
    ensemble(obs, act_b, detach_weights=True).sum().backward()
    th.testing.assert_close(act_a.grad, act_b.grad)
    assert act_b.grad.abs().sum() > 0
    assert all(p.grad is None for p in ensemble.parameters())


def test_heads_of_different_shapes_are_refused():
    th.manual_seed(0)
    other = nn.Sequential(*create_mlp(OBS + ACT, 1, [16, 16]))
    with pytest.raises(EnsembleError, match="different layer shapes"):
        EnsembleCritic.from_mlps([*_heads(2), other])


def test_sample_actions_is_sb3s_action_log_prob():
    model = SAC("MlpPolicy", make_env("lunar-lander", seed=0), **sac_kwargs(TINY, 0))
    obs, _ = _batch(size=64)
    th.manual_seed(5)
    actions_sb3, log_prob_sb3 = model.actor.action_log_prob(obs)
    th.manual_seed(5)
    actions, log_prob = sample_actions(model.actor, obs)
    th.testing.assert_close(actions, actions_sb3, rtol=1e-5, atol=1e-6)
    th.testing.assert_close(log_prob, log_prob_sb3.reshape(-1, 1), rtol=1e-4, atol=1e-4)


def test_learner_starts_from_sb3s_initialisation():
    """Q's heads and target are the ones SB3's SAC builds with the same seed."""
    learner = build_learner("lunar-lander", "ef-100", None, TINY, seed=3)
    critic, target = learner.model.critic, learner.model.critic_target
    assert critic.n_nets == 4 and target.n_nets == 2
    sb3 = SAC("MlpPolicy", make_env("lunar-lander", seed=3), **sac_kwargs(TINY, 3))
    for i, head in enumerate(sb3.policy.critic.q_networks):
        linears = [m for m in head if isinstance(m, nn.Linear)]
        for w, lin in zip(critic.weights, linears, strict=True):
            th.testing.assert_close(w[i], lin.weight.T)
    for w, wt in zip(critic.weights, target.weights, strict=True):
        th.testing.assert_close(w[:2], wt)
    # H's heads are fresh nets of their own, not copies of Q's.
    assert not th.allclose(critic.weights[0][2], critic.weights[0][0])


# the learner bench's teacher: main engine off = good, no cost of its own
_Teacher = bench_learners().ScriptedTeacher


def _reference_update(ref, data, labels, model) -> None:
    """One step of the update in its plain form: SB3 modules, one network at a time."""
    obs = data.observations
    actions_pi, log_prob = ref["actor"].action_log_prob(obs)
    log_prob = log_prob.reshape(-1, 1)
    ent_coef = th.exp(ref["log_ent_coef"].detach())
    ent_loss = -(ref["log_ent_coef"] * (log_prob + model.target_entropy).detach()).mean()
    ref["ent_opt"].zero_grad()
    ent_loss.backward()
    ref["ent_opt"].step()
    with th.no_grad():
        next_actions, next_log_prob = ref["actor"].action_log_prob(data.next_observations)
        x = th.cat([data.next_observations, next_actions], dim=1)
        next_q = th.cat([q(x) for q in ref["target"]], dim=1).min(dim=1, keepdim=True).values
        next_q = next_q - ent_coef * next_log_prob.reshape(-1, 1)
        target_q = data.rewards + (1 - data.dones) * model.gamma * next_q
    x = th.cat([obs, data.actions], dim=1)
    critic_loss = 0.5 * sum(F.mse_loss(q(x), target_q) for q in ref["q"])
    human_loss = 0.5 * sum(F.mse_loss(h(x), labels) for h in ref["h"])
    ref["q_opt"].zero_grad()
    ref["h_opt"].zero_grad()
    (critic_loss + human_loss).backward()
    ref["q_opt"].step()
    ref["h_opt"].step()
    x = th.cat([obs, actions_pi], dim=1)
    qs = th.cat([q(x) for q in ref["q"]], dim=1)
    hs = th.cat([h(x) for h in ref["h"]], dim=1)
    if model.actor_objective == "min-of-mix":  # the authors': min over the twin pairs
        mixed = (qs + model.lambda_h * hs) / (1 + model.lambda_h)
        objective = mixed.min(dim=1, keepdim=True).values
    else:
        min_q = qs.min(dim=1, keepdim=True).values
        min_h = hs.min(dim=1, keepdim=True).values
        objective = (min_q + model.lambda_h * min_h) / (1 + model.lambda_h)
    actor_loss = (ent_coef * log_prob - objective).mean()
    ref["actor_opt"].zero_grad()
    actor_loss.backward()
    ref["actor_opt"].step()
    with th.no_grad():
        for q, qt in zip(ref["q"], ref["target"], strict=True):
            for p, pt in zip(q.parameters(), qt.parameters(), strict=True):
                pt.mul_(1 - model.tau).add_(p, alpha=model.tau)


def _unstack(ensemble: EnsembleCritic, nets: range) -> list[nn.Sequential]:
    out = []
    for i in nets:
        mlp = nn.Sequential(*create_mlp(ensemble.weights[0].shape[1], 1, list(ensemble.net_arch)))
        linears = [m for m in mlp if isinstance(m, nn.Linear)]
        with th.no_grad():
            for w, b, lin in zip(ensemble.weights, ensemble.biases, linears, strict=True):
                lin.weight.copy_(w[i].T)
                lin.bias.copy_(b[i, 0])
        out.append(mlp)
    return out


@pytest.mark.parametrize("objective", ["min-of-mix", "mix-of-mins"])
def test_train_steps_equal_the_plain_per_network_update(objective):
    """The batched update is the algorithm's update: same batch, same noise, same result."""
    config = TINY.replace(actor_objective=objective)
    learner = build_learner("lunar-lander", "ef-100", _Teacher(), config, seed=0)
    assert learner.model.actor_objective == objective
    learner.learn(160)  # 60 updates from SB3's initialisation, so Adam has state
    model = learner.model
    lr = model.lr_schedule(1)
    ref = {
        "actor": copy.deepcopy(model.actor),
        "q": _unstack(model.critic, range(2)),
        "h": _unstack(model.critic, range(2, 4)),
        "target": _unstack(model.critic_target, range(2)),
        "log_ent_coef": model.log_ent_coef.detach().clone().requires_grad_(True),
    }
    ref["actor_opt"] = th.optim.Adam(ref["actor"].parameters(), lr=lr)
    ref["q_opt"] = th.optim.Adam([p for q in ref["q"] for p in q.parameters()], lr=lr)
    ref["h_opt"] = th.optim.Adam([p for h in ref["h"] for p in h.parameters()], lr=lr)
    ref["ent_opt"] = th.optim.Adam([ref["log_ent_coef"]], lr=lr)
    # Fresh Adam states on both sides (the reference has no history to copy).
    for opt in (model.actor.optimizer, model.critic.optimizer, model.ent_coef_optimizer):
        opt.state.clear()
    before = model.critic.weights[0].detach().clone()
    buffer = model.replay_buffer
    for step in range(5):
        np.random.seed(step)
        data, labels = buffer.sample_with_feedback(32)
        assert labels.abs().sum() > 0  # EF-100%: every stored step carries a label
        buffer.sample_with_feedback = lambda n, d=data, lab=labels: (d, lab)
        th.manual_seed(100 + step)
        model.train(gradient_steps=1, batch_size=32)
        th.manual_seed(100 + step)
        _reference_update(ref, data, labels, model)
    del buffer.sample_with_feedback

    tol = {"rtol": 1e-4, "atol": 1e-5}
    for p, q in zip(model.actor.parameters(), ref["actor"].parameters(), strict=True):
        th.testing.assert_close(p, q, **tol)
    th.testing.assert_close(model.log_ent_coef, ref["log_ent_coef"], **tol)
    for name, ensemble, nets in (
        ("q", model.critic, ref["q"] + ref["h"]),
        ("target", model.critic_target, ref["target"]),
    ):
        for i, mlp in enumerate(nets):
            linears = [m for m in mlp if isinstance(m, nn.Linear)]
            for w, b, lin in zip(ensemble.weights, ensemble.biases, linears, strict=True):
                th.testing.assert_close(w[i], lin.weight.T, **tol, msg=f"{name} net {i}")
                th.testing.assert_close(b[i, 0], lin.bias, **tol, msg=f"{name} net {i}")
    # The update moved the nets (the comparison is not between untouched copies).
    assert (model.critic.weights[0] - before).abs().amax(dim=(1, 2)).min() > 1e-4


def test_human_value_is_the_min_of_hs_heads_and_plain_sac_has_none():
    learner = build_learner("lunar-lander", "ef-100", _Teacher(), TINY, seed=0)
    model = learner.model
    obs, env_action = np.linspace(-1, 1, OBS).astype(np.float32), np.array([0.3, -0.2])
    with th.no_grad():
        _, h = model.q_and_h(
            th.as_tensor(obs[None]), th.as_tensor(env_action[None], dtype=th.float32)
        )
    assert model.human_value(obs, env_action) == pytest.approx(float(h.min()), abs=1e-6)
    plain = build_learner("lunar-lander", "sac", None, TINY, seed=0).model
    assert not plain.uses_human_critic
    assert plain.human_value(obs, env_action) == 0.0
    assert type(plain.critic).__name__ == "ContinuousCritic"  # SB3's own networks and update


def test_a_human_critic_with_other_layers_trains_and_resumes(tmp_path):
    """human_net_arch unlike SAC's: H is its own two-net ensemble, saved and restored."""
    from learners.evaluative import load_learner

    config = TINY.replace(human_net_arch=(16,))
    learner = build_learner("lunar-lander", "ef-100", _Teacher(), config, seed=1)
    model = learner.model
    assert model.critic.n_nets == 2 and model.separate_human_critic.net_arch == (16,)
    before = model.separate_human_critic.weights[0].detach().clone()
    learner.learn(130)
    assert not th.allclose(model.separate_human_critic.weights[0], before)  # H is trained
    learner.save(tmp_path / "ckpt.pt")
    obs, env_action = np.zeros(OBS, dtype=np.float32), np.array([0.5, 0.1])
    h_saved = model.human_value(obs, env_action)
    learner.learn(140)  # before loading: building a learner draws from the global RNGs
    resumed = load_learner(tmp_path / "ckpt.pt", _Teacher())
    assert resumed.model.separate_human_critic is not None
    assert resumed.model.human_value(obs, env_action) == h_saved
    resumed.learn(140)
    a = learner.model.replay_buffer.actions[130:140, 0]
    b = resumed.model.replay_buffer.actions[130:140, 0]
    np.testing.assert_array_equal(a[0], b[0])  # the very next action: bit-identical
    # Later steps agree to float rounding (plain SB3 SAC drifts by ~1e-6 after a resume too).
    np.testing.assert_allclose(a, b, atol=1e-3)

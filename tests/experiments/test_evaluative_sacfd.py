"""SAC from demonstrations (the Placing-Sim oracle's learner): demo share, Q-filter, pretraining.

Real Placing-Sim (robosuite/MuJoCo), real SB3 buffers and networks (tiny); nothing is faked.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer

from experiments.evaluative.sacfd import DemoBufferError, SACfD
from learners.evaluative.tasks import make_env

DEMO_ACTION = np.array([0.5, -0.5, 0.25, 0.75], dtype=np.float32)


def _buffer(env, n: int, action: np.ndarray, obs_mark: float) -> ReplayBuffer:
    """n transitions of one action; observations tagged in dimension 3 (holding = +/-1)."""
    buf = ReplayBuffer(n, env.observation_space, env.action_space, device="cpu")
    rng = np.random.default_rng(0)
    for _ in range(n):
        obs = np.array([*rng.uniform(-0.1, 0.1, 2), 1.0, obs_mark], dtype=np.float32)
        buf.add(obs[None], obs[None], action[None], np.array([0.0]), np.array([False]), [{}])
    return buf


@pytest.fixture()
def model():
    env = make_env("placing-sim")
    m = SACfD(
        "MlpPolicy",
        env,
        demo_share=0.25,
        bc_weight=1.0,
        batch_size=16,
        learning_starts=0,
        policy_kwargs={"net_arch": [16]},
        device="cpu",
        seed=0,
    )
    m.replay_buffer = _buffer(env, 64, -DEMO_ACTION, obs_mark=-1.0)  # online rows: mark -1
    m.set_demos(_buffer(env, 64, DEMO_ACTION, obs_mark=1.0))  # demo rows: mark +1
    yield m
    env.close()


def test_every_batch_holds_the_demo_share(model) -> None:
    for _ in range(5):
        batch, n_demo = model.sample_batch(16)
        assert n_demo == 4 and batch.observations.shape[0] == 16
        marks = batch.observations[:, 3].numpy()
        assert np.all(marks[:4] == 1.0) and np.all(marks[4:] == -1.0)
    model.replay_buffer = ReplayBuffer(8, model.observation_space, model.action_space)
    assert model.sample_batch(16)[1] == 16  # no online data yet: demos only


def _linear_critic(model: SACfD, weights: th.Tensor) -> None:
    """Both critics become Q(s, a) = 10 + weights . a (one linear ReLU unit, kept positive)."""
    for q_net in model.critic.q_networks:
        first, last = q_net[0], q_net[-1]
        for layer in (first, last):
            th.nn.init.zeros_(layer.weight)
            th.nn.init.zeros_(layer.bias)
        first.weight.data[0, 4:] = weights  # input = (obs 4, action 4)
        first.bias.data[0] = 10.0
        last.weight.data[0, 0] = 1.0


def test_q_filter_masks_bc_where_the_policy_is_already_better(model) -> None:
    batch, n_demo = model.sample_batch(16)
    obs, demo_actions = batch.observations[:n_demo], batch.actions[:n_demo]
    mean_actions = model.actor(obs, deterministic=True).detach()
    direction = (demo_actions - mean_actions).sign()
    assert th.all(direction == direction[0])  # an untrained actor sits near 0 everywhere
    _linear_critic(model, direction[0])  # the demo action scores higher
    loss, kept = model.bc_loss(obs, demo_actions)
    assert kept == 1.0 and loss.item() > 0.0
    _linear_critic(model, -direction[0])  # the policy's own action scores higher
    loss, kept = model.bc_loss(obs, demo_actions)
    assert kept == 0.0 and loss.item() == 0.0
    model.q_filter = False  # no filter: behaviour cloning everywhere
    assert model.bc_loss(obs, demo_actions)[1] == 1.0


def test_pretraining_clones_the_demo_action_and_keeps_the_actor_during_critic_steps(
    model,
) -> None:
    obs = th.tensor([[0.0, 0.0, 1.0, 1.0]])
    model.pretrain(bc_steps=800, critic_steps=0, batch_size=16)
    cloned = model.actor(obs, deterministic=True).detach().numpy()[0]
    assert np.abs(cloned - DEMO_ACTION).max() < 0.1
    critic_before = [p.detach().clone() for p in model.critic.parameters()]
    model.pretrain(bc_steps=0, critic_steps=5, batch_size=16)
    held = model.actor(obs, deterministic=True).detach().numpy()[0]
    assert np.array_equal(held, cloned)  # actor held while the critics learn
    assert any(
        not th.equal(a, b) for a, b in zip(critic_before, model.critic.parameters(), strict=True)
    )
    assert model.replay_buffer.size() == 64  # the online buffer is back


def test_training_needs_demos() -> None:
    env = make_env("placing-sim")
    m = SACfD("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, device="cpu")
    with pytest.raises(DemoBufferError):
        m.pretrain(1, 0)
    with pytest.raises(DemoBufferError):
        m.train(1, 8)
    env.close()


def test_placing_sacfd_run_keeps_no_check_before_select_after(tmp_path) -> None:
    from experiments.evaluative.oracle_training import (
        OracleConfig,
        PotentialShaping,
        evaluate_oracle,
    )
    from experiments.evaluative.placing_oracle import PlacingSACfD, run_sacfd
    from learners.evaluative.config import sac_kwargs

    config = OracleConfig(total_steps=60, net_arch=(16,), batch_size=32, reward_scale=10.0)
    settings = PlacingSACfD(
        steps=60,
        demo_episodes=3,
        bc_pretrain_steps=20,
        critic_pretrain_steps=5,
        learning_starts=10,
        eval_every=30,
        eval_episodes=1,
        select_after=60,
    )

    def shaped():
        return PotentialShaping(make_env("placing-sim", seed=0), "placing-sim", 0.99, 10.0)

    def judge(m, n):
        return evaluate_oracle(m, "placing-sim", n)

    kwargs = sac_kwargs(config, 0)
    model, record = run_sacfd(config, tmp_path, 0, kwargs, shaped, judge, settings, progress=False)
    assert [h["step"] for h in record["history"]] == [0, 30, 60]
    assert record["best"]["step"] == 60  # the demo-only critic at step 0 is never shipped
    assert record["demos"]["transitions"] == model.demo_buffer.size() > 0
    assert (tmp_path / "best.zip").exists() and model.num_timesteps == 60

"""The registry and the contract every task env keeps (names others code against)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sim


@pytest.fixture(scope="module", params=sim.TASK_NAMES)
def env(request):
    e = sim.make(request.param, render_size=(160, 120))
    yield e
    e.close()


def test_task_names():
    assert sim.TASK_NAMES == ("lunar-lander", "reaching-sim", "placing-sim")


def test_unknown_task_is_a_task_error():
    with pytest.raises(sim.TaskError, match="unknown task"):
        sim.make("pong")


def test_contract(env):
    assert isinstance(env, gym.Env) and isinstance(env, sim.TaskEnv)
    assert isinstance(env.action_space, gym.spaces.Box)
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert info["is_success"] is False
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert isinstance(reward, float) and isinstance(info["is_success"], bool)
    assert env.observation_space.contains(obs)
    g = env.scene_graph()
    assert g.dtype == bool and g.shape == (len(env.scene_graph_names),)
    assert np.array_equal(g, env.scene_graph(obs, env.last_action))
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert env.decision_hz in (5, 50) and env.max_episode_steps > 0
    assert env.metadata["render_fps"] == env.decision_hz


def test_passes_gymnasiums_env_checker(env):
    import warnings

    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no spec": made by sim.make, not gymnasium.make
        check_env(env)


def test_random_episodes_end_by_truncation_or_termination(env):
    env.reset(seed=1)
    env.action_space.seed(1)
    steps = 0
    while True:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
        assert not (terminated and truncated)
        if terminated or truncated:
            break
    assert steps <= env.max_episode_steps
    assert truncated == (steps == env.max_episode_steps and not terminated)


def test_bad_action_shape_is_rejected(env):
    env.reset(seed=0)
    with pytest.raises(sim.TaskError, match="shape"):
        env.step(np.zeros(7))


def test_real_tasks_need_a_configured_robot(monkeypatch):
    # Reaching-Real / Placing-Real are in the catalog, built on the configured arm only.
    monkeypatch.delenv("DUALGUIDE_ROBOT", raising=False)
    assert "reaching-real" not in sim.TASK_NAMES
    with pytest.raises(sim.TaskError, match="DUALGUIDE_ROBOT"):
        sim.make("reaching-real")

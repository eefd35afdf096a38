"""The Placing-Sim oracle's curriculum: phase-1 wrapper, scripted controller, demo warm start.

Real Placing-Sim (robosuite/MuJoCo) and a real (tiny) SB3 SAC; nothing is faked.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from experiments.evaluative.placing_curriculum import (
    PLACING_CURRICULUM,
    HoldGripper,
    fill_with_demos,
    scripted_action,
)
from learners.evaluative.tasks import make_env

QUIET = dataclasses.replace(PLACING_CURRICULUM, demo_noise=0.0, demo_episodes=2)


def test_phase_one_holds_the_gripper_closed_whatever_the_command() -> None:
    env = HoldGripper(make_env("placing-sim"), QUIET, gamma=0.99, reward_scale=10.0)
    obs, _ = env.reset(seed=3)
    for _ in range(3):
        obs, _, terminated, _, info = env.step(np.array([0.0, 0.0, 0.0, -1.0]))
        assert obs[3] > 0.0 and not info.get("released", False) and not terminated
    env.close()


def test_scripted_controller_reaches_the_region_then_solves_the_task() -> None:
    rng = np.random.default_rng(0)
    env = HoldGripper(make_env("placing-sim"), QUIET, gamma=0.99, reward_scale=10.0)
    obs, _ = env.reset(seed=5)
    done, reward, info = False, 0.0, {}
    while not done:
        obs, reward, terminated, truncated, info = env.step(scripted_action(obs, env, QUIET, rng))
        done = terminated or truncated
    assert info["is_success"] and env.reached(obs) and reward > 5.0  # +10 on arrival
    env.close()
    task = make_env("placing-sim")
    obs, _ = task.reset(seed=5)
    done = False
    while not done:
        obs, reward, terminated, truncated, info = task.step(scripted_action(obs, task, QUIET, rng))
        done = terminated or truncated
    assert info.get("released") and info["is_success"] and reward == 1.0
    task.close()


def test_demos_land_in_the_sac_replay_buffer() -> None:
    from stable_baselines3 import SAC

    env = HoldGripper(make_env("placing-sim"), QUIET, gamma=0.99, reward_scale=10.0)
    model = SAC("MlpPolicy", env, buffer_size=500, policy_kwargs={"net_arch": [8]}, device="cpu")
    stats = fill_with_demos(model, env, QUIET, seed=0)
    buffer = model.replay_buffer
    assert buffer.size() == stats["demo_steps"] > 0 and stats["demo_success"] == 1.0
    assert np.all(buffer.actions[: buffer.size(), 0, 3] > 0.0)  # the controller holds on the way
    assert buffer.dones[: buffer.size()].sum() == 2  # each episode ends on reaching the region
    env.close()


def test_early_release_demos_show_the_failed_drop() -> None:
    from stable_baselines3 import SAC

    env = make_env("placing-sim")
    model = SAC("MlpPolicy", env, buffer_size=500, policy_kwargs={"net_arch": [8]}, device="cpu")
    stats = fill_with_demos(model, env, QUIET, seed=0, episodes=3, early_release=1.0)
    n = model.replay_buffer.size()
    ends = model.replay_buffer.rewards[:n][model.replay_buffer.dones[:n] > 0]
    # a drop is drawn among the first 14 steps: one that comes after the arrival is a success
    assert stats["demo_success"] < 1.0 and np.sum(ends == -1.0) == round(
        3 * (1 - stats["demo_success"])
    )
    assert set(ends.tolist()) <= {-1.0, 1.0}
    env.close()

"""Downstream check: SAC trained on the learned reward theta_hat^T phi vs on the true one.

The learned reward is what a preference trial produces; its use is a policy. Each run
learns theta_hat with a preference method against the oracle, then trains SB3's SAC on the
task with the environment's reward replaced by theta^T phi(s, a) (for theta_hat and for
the true theta), and measures the task's success (``info["is_success"]``) of the
deterministic policy. On a terminating step the final state's phi(s_T, 0) is added, as in
the pooled trajectories' Phi (see :mod:`learners.preference.pool`).

Budgets are short so that they run on a 2-core CPU: [64, 64] networks, batch 256, one
gradient step per environment step, a few thousand steps (Table 4's budgets are far longer).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from learners.preference.config import PreferenceConfig, preset
from learners.preference.features import TRUE_THETA, feature_spec
from learners.preference.learner import PreferenceLearner
from learners.preference.pool import config_pool, make_env
from learners.preference.teachers import PreferenceOracle
from learners.preference.trajectory import TrajectoryPool


class LinearFeatureReward(gym.Wrapper):
    """Replaces the task's reward with theta^T phi(s, a) from the scene graph (Eq. 2 per step).

    env: the task env (``sim.make``); theta: the reward weights; task: the task's name.
    """

    def __init__(self, env: gym.Env, theta: np.ndarray, task: str) -> None:
        super().__init__(env)
        self.theta = np.asarray(theta, dtype=float)
        self.features = feature_spec(task)
        self.names = list(env.unwrapped.scene_graph_names)
        self._obs: np.ndarray | None = None

    def _phi(self, obs: np.ndarray, action: np.ndarray) -> np.ndarray:
        g = self.env.unwrapped.scene_graph(obs, action)
        return self.features.phi(g[None], obs[None], np.asarray(action, float)[None], self.names)[0]

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._obs = np.asarray(obs, dtype=float)
        return obs, info

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=float), -1, 1)
        r = float(self.theta @ self._phi(self._obs, a))
        obs, env_r, term, trunc, info = self.env.step(action)
        self._obs = np.asarray(obs, dtype=float)
        if term:
            r += float(self.theta @ self._phi(self._obs, np.zeros_like(a)))
        info = {**info, "env_reward": env_r}
        return obs, r, term, trunc, info


@dataclass
class DownstreamResult:
    """One SAC run on one reward."""

    task: str
    reward: str  # "learned (<method>)" or "true"
    seed: int
    steps: int
    alignment: float | None  # None for the task's own reward
    success_rate: float
    mean_episode_length: float
    train_seconds: float
    theta: list[float]


def evaluate(model: Any, env: gym.Env, episodes: int, seed: int) -> tuple[float, float]:
    """Success rate and mean episode length of the deterministic policy."""
    successes, lengths = 0, []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        done, n, ok = False, 0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, term, trunc, info = env.step(action)
            ok = ok or bool(info.get("is_success", False))
            done, n = term or trunc, n + 1
        successes += ok
        lengths.append(n)
    return successes / episodes, float(np.mean(lengths))


def train_on_reward(
    task: str, theta: np.ndarray | None, steps: int, seed: int, eval_episodes: int = 20
) -> tuple[float, float, float]:
    """Train SAC on theta^T phi (None: the task's own reward) for ``steps`` steps.

    Returns (success rate, mean episode length, training seconds).
    """
    import torch
    from stable_baselines3 import SAC

    torch.set_num_threads(1)
    env = make_env(task)
    if theta is not None:
        env = LinearFeatureReward(env, theta, task)
    env.reset(seed=seed)
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=7.5e-4,
        buffer_size=max(steps, 1000),
        batch_size=256,
        learning_starts=min(200, steps // 4),
        train_freq=1,
        gradient_steps=1,
        gamma=0.99,
        policy_kwargs={"net_arch": [64, 64]},
        seed=seed,
        verbose=0,
    )
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    seconds = time.perf_counter() - t0
    success, length = evaluate(model, make_env(task), eval_episodes, seed=10_000 + seed)
    env.close()
    return success, length, seconds


def run_downstream(
    task: str,
    method: str,
    seeds: list[int],
    steps: int,
    out: Path | str,
    rewards: tuple[str, ...] = ("learned", "true"),
    config: PreferenceConfig | None = None,
    pool: TrajectoryPool | None = None,
    eval_episodes: int = 20,
) -> list[DownstreamResult]:
    """For each seed: learn theta_hat with ``method``, train SAC on each of ``rewards``.

    rewards: "learned" (theta_hat^T phi), "true" (the oracle's theta^T phi) and "task" (the
    environment's own reward, a reference for what SAC reaches at this budget).

    config, pool: the preference run's settings and pool (None: the task's preset and
    cached pool); eval_episodes: episodes of the success measure.
    Each finished (reward, seed) run is appended to ``<out>/downstream.jsonl`` at once and
    skipped on a rerun.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "downstream.jsonl"
    done = [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
    results = [DownstreamResult(**d) for d in done]
    have = {(d["reward"], d["seed"], d["steps"]) for d in done}
    config = config or preset(task)
    if pool is None:
        pool = config_pool(task, config)
    truth = TRUE_THETA[task]
    for seed in seeds:
        learner = PreferenceLearner(
            task, method, PreferenceOracle(truth), config, seed=seed, pool=pool
        )
        theta_hat = learner.run()
        arms = {f"learned ({method})": theta_hat, "true": truth, "task": None}
        for name, theta in arms.items():
            if name.split(" ")[0] not in rewards or (name, seed, steps) in have:
                continue
            success, length, secs = train_on_reward(task, theta, steps, seed, eval_episodes)
            shown = truth if theta is None else theta
            align = None if theta is None else float(theta @ truth / np.linalg.norm(theta))
            res = DownstreamResult(
                task, name, seed, steps, align, success, length, secs, [float(v) for v in shown]
            )
            with open(log, "a") as f:
                f.write(json.dumps(asdict(res)) + "\n")
            results.append(res)
    return results


def markdown_downstream(paths: list[Path | str]) -> str:
    """A markdown table of downstream runs: success per seed and mean episode length."""
    rows = []
    for p in paths:
        if Path(p).exists():
            rows += [json.loads(line) for line in Path(p).read_text().splitlines() if line]
    lines = [
        "| SAC steps | reward | seeds | success per seed | mean success | mean episode length |",
        "|---|---|---|---|---|---|",
    ]
    keys = sorted({(r["steps"], r["reward"]) for r in rows}, key=lambda k: (k[0], k[1]))
    for steps, reward in keys:
        rs = sorted(
            (r for r in rows if (r["steps"], r["reward"]) == (steps, reward)),
            key=lambda r: r["seed"],
        )
        succ = [r["success_rate"] for r in rs]
        per_seed = ", ".join(f"{v:.2f}" for v in succ)
        length = np.mean([r["mean_episode_length"] for r in rs])
        lines.append(
            f"| {steps} | {reward} | {len(rs)} | {per_seed} | {np.mean(succ):.2f} | {length:.1f} |"
        )
    return "\n".join(lines)

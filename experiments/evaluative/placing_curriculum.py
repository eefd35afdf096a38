"""Two-phase curriculum for the Placing-Sim oracle, and the scripted demonstrator it shares.

``train-oracle --task placing-sim`` now uses SAC from demonstrations (``placing_oracle``);
this curriculum (best 7/20) stays available: pass a ``PlacingCurriculum`` as
``train_oracle(..., curriculum=...)``. ``scripted_action`` and ``fill_with_demos`` feed both.

Appendix section 2: "To speed up training in the challenging Placing-Real task, we train
the robot to move to the target area first, then train the gripper to release the ball."
We apply that curriculum to the oracle's own training (the learners under study are not
changed). Plain SAC on the shaped task reward never found a success (17.5k steps, 0/10 at
every check): any release away from the hoop ends the episode with -1 and random
exploration opens the gripper (command < 0) on about half of its steps, so SAC learned
never to release.

- Phase 1 (``HoldGripper``, training only): the gripper command is held closed, so the
  ball can never be dropped; the reward is potential-based shaping toward the release
  region (within ``release_radius`` of the hoop's axis and ``release_margin`` above the
  no-entry zone) plus ``reward_scale`` x 1 and termination on reaching it, and
  ``reward_scale`` x -1 on a step whose command would have opened the gripper (the
  outcome of such a release, the episode going on), so the policy learns to keep it shut.
- Phase 2: the real Placing-Sim (release enabled) with the oracle's usual reward (task
  reward x ``reward_scale`` + ``PotentialShaping``), fine-tuning the phase-1 networks with a
  fresh replay buffer (phase-1 transitions belong to another MDP), so the policy learns to
  keep the ball until it is above the hoop and to release it there.

Exploration aid (departure, stated): each phase's replay buffer is warm-started with
``demo_episodes`` episodes of a hand-written goal-seeking controller (``scripted_action``:
rise above the no-entry zone, move over the hoop's centre, release there; Gaussian noise
on its motion), inserted into SAC's buffer before training. The shipped figure is measured
on the task's own reward by ``evaluate_oracle`` (deterministic policy, 20 episodes).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th

from learners.evaluative.tasks import make_env
from sim.catalog import PLACING_SIM


@dataclass(frozen=True)
class ScriptedDemos:
    """The scripted goal-seeking demonstrations a Placing-Sim oracle starts from.

    demo_episodes: scripted-controller episodes put into the buffer (0 = none).
    demo_noise: sd of the Gaussian noise on the controller's motion command.
    demo_early_release: share of demo episodes that release at a random step on the way
    (they show the -1 of a release away from the hoop).
    """

    demo_episodes: int = 30
    demo_noise: float = 0.3
    demo_early_release: float = 0.3


@dataclass(frozen=True)
class PlacingCurriculum(ScriptedDemos):
    """Budgets and the release region of the Placing-Sim oracle's two-phase curriculum.

    phase1_steps / phase2_steps: most env steps of each phase (phase 1 stops early once
    ``phase1_target`` of its evaluation episodes reach the region).
    release_radius: horizontal distance to the hoop's axis that counts as "above the hoop".
    release_margin: height above the no-entry zone's top (metres) of the release region.
    demo_episodes, demo_noise, demo_early_release (:class:`ScriptedDemos`): the scripted
    episodes put into each phase's buffer; the early releases show phase 2 the -1.
    premature_penalty: phase 1 subtracts this x ``reward_scale`` on a step whose gripper
    command is < 0 (the -1 of a release away from the hoop, without the drop): without it
    the policy's gripper command stays random (it does not matter in phase 1) and phase 2
    starts by dropping the ball on about half of its steps (measured: fine-tuning then
    collapsed to 0/10 within 2k steps, in 5 variants of its learning rate and entropy).
    phase1_terminate: end a phase-1 episode on arrival (the brief's +1 / termination);
    False pays the +1 on every step spent in the region instead, so the policy learns to
    stop over the hoop's centre rather than overshoot to the ring's edge.
    phase2_demo_episodes: demo episodes put into phase 2's fresh buffer.
    phase2_learning_rate: SAC's learning rate while fine-tuning.
    phase2_ent_coef: a fixed entropy coefficient in phase 2 (None keeps SAC's automatic
    one; fixed 0.02 and 0.005 did no better without the premature-release penalty).
    eval_every: env steps between evaluations in both phases.
    """

    phase1_steps: int = 4_000
    phase2_steps: int = 6_000
    phase1_target: float = 0.9
    release_radius: float = 0.02
    release_margin: float = 0.02
    premature_penalty: float = 1.0
    phase1_terminate: bool = True
    phase2_demo_episodes: int = 300
    phase2_learning_rate: float = 1e-3
    phase2_ent_coef: float | None = None
    eval_every: int = 500


PLACING_CURRICULUM = PlacingCurriculum()


def _release_point(env: gym.Env, margin: float) -> np.ndarray:
    lay = env.unwrapped.layout
    hx, hy, _ = lay.hoop_centre
    return np.array([hx, hy, lay.hoop_top + lay.zone_clearance + margin])


def scripted_action(
    state: np.ndarray, env: gym.Env, curriculum: PlacingCurriculum, rng: np.random.Generator
) -> np.ndarray:
    """The goal-seeking controller: rise above the zone, go over the hoop, release there."""
    base = env.unwrapped
    lay, step = base.layout, base.step_size
    target = _release_point(env, curriculum.release_margin + 0.02)
    x, y, z = (float(v) for v in state[:3])
    half = lay.outer_radius + lay.zone_margin + 0.02
    low = z < target[2] - 0.01
    near = abs(x - target[0]) < half and abs(y - target[1]) < half
    delta = np.array([0.0, 0.0, target[2] - z]) if low and near else target - state[:3]
    move = np.clip(delta / step + rng.normal(0.0, curriculum.demo_noise, 3), -1.0, 1.0)
    horizontal = np.hypot(x - target[0], y - target[1])
    release = horizontal < curriculum.release_radius * 0.6 and z > target[2] - 0.02
    grip = rng.uniform(-1.0, -0.2) if release else rng.uniform(0.2, 1.0)
    return np.array([*move, grip], dtype=np.float32)


class HoldGripper(gym.Wrapper):
    """Phase 1 (training only): the gripper stays closed; reward leads to the release region."""

    def __init__(
        self, env: gym.Env, curriculum: PlacingCurriculum, gamma: float, reward_scale: float
    ) -> None:
        super().__init__(env)
        self.curriculum, self.gamma, self.reward_scale = curriculum, gamma, reward_scale
        self.target = _release_point(env, curriculum.release_margin)
        self._phi = 0.0

    def reached(self, state: np.ndarray) -> bool:
        """Whether the gripper is in the release region above the hoop."""
        horizontal = np.hypot(state[0] - self.target[0], state[1] - self.target[1])
        return bool(horizontal < self.curriculum.release_radius and state[2] >= self.target[2])

    def potential(self, state: np.ndarray) -> float:
        """Phi(s) = -(horizontal distance to the hoop's axis + height missing) / step size."""
        horizontal = float(np.hypot(state[0] - self.target[0], state[1] - self.target[1]))
        missing = max(0.0, float(self.target[2] - state[2]))
        return -(horizontal + missing) / self.env.unwrapped.step_size

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._phi = self.potential(obs)
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        held = np.array(action, dtype=np.float32).copy()
        held[3] = 1.0  # the gripper command is held closed: no release in phase 1
        obs, _, terminated, truncated, info = self.env.step(held)
        reached = self.reached(obs)
        info = {**info, "is_success": reached, "premature_release": bool(action[3] < 0.0)}
        terminated = bool(terminated or (reached and self.curriculum.phase1_terminate))
        phi_next = 0.0 if terminated else self.potential(obs)
        reward = self.reward_scale * float(reached) + self.gamma * phi_next - self._phi
        if action[3] < 0.0:  # the -1 such a release would get, without ending the episode
            reward -= self.curriculum.premature_penalty * self.reward_scale
        self._phi = phi_next
        return obs, reward, terminated, truncated, info


def fill_with_demos(
    model: Any,
    env: gym.Env,
    curriculum: PlacingCurriculum,
    seed: int,
    episodes: int | None = None,
    early_release: float = 0.0,
) -> dict[str, float]:
    """Put scripted episodes (``demo_episodes`` by default) into the model's replay buffer.

    early_release: share of episodes that open the gripper at a random step on the way.
    """
    rng = np.random.default_rng(seed)
    steps, successes = 0, 0
    episodes = curriculum.demo_episodes if episodes is None else episodes
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        done, info, t = False, {}, 0
        drop_at = int(rng.integers(1, 15)) if rng.random() < early_release else -1
        while not done:
            action = scripted_action(obs, env, curriculum, rng)
            t += 1
            if t == drop_at:
                action[3] = rng.uniform(-1.0, -0.2)
            next_obs, reward, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            timeout = {"TimeLimit.truncated": bool(truncated and not terminated)}
            model.replay_buffer.add(
                obs[None],
                next_obs[None],
                action[None],
                np.array([reward]),
                np.array([done]),
                [timeout],
            )
            obs, steps = next_obs, steps + 1
        successes += int(bool(info.get("is_success", False)))
    return {"demo_steps": steps, "demo_success": successes / max(episodes, 1)}


def evaluate_reach(model: Any, curriculum: PlacingCurriculum, episodes: int) -> dict[str, float]:
    """Phase-1 quality: how often the deterministic policy reaches the release region."""
    env = HoldGripper(make_env(PLACING_SIM.name), curriculum, 0.99, 1.0)
    reached = 0
    for i in range(episodes):
        obs, _ = env.reset(seed=100_000 + i)
        done, info = False, {}
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        reached += int(info["is_success"])
    env.close()
    return {"success_rate": reached / episodes, "mean_return": 0.0, "episodes": episodes}


def run_curriculum(
    config: Any,
    out: Path,
    seed: int,
    make_sac: Callable[[gym.Env], Any],
    shaped_env: Callable[[], gym.Env],
    evaluate: Callable[[Any, int], dict[str, float]],
    resume: str | Path | None = None,
    curriculum: PlacingCurriculum = PLACING_CURRICULUM,
) -> tuple[Any, dict[str, Any]]:
    """Phase 1 (move there, gripper held) then phase 2 (real task); returns model and record.

    config: the ``OracleConfig`` (its ``total_steps`` caps phase 1 + phase 2). resume: a
    SAC zip to start phase 2 from (phase 1 is skipped). Keeps ``phase1.zip``, ``best.zip``,
    ``last.zip`` and ``log.jsonl`` in ``out``.
    """
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    record: dict[str, Any] = {"best": None, "history": [], "curriculum": asdict(curriculum)}
    started = time.time()
    total = config.total_steps
    phase1 = min(curriculum.phase1_steps, total // 3)

    def callback(phase: str, judge: Callable[[Any], dict[str, float]], target: float) -> Any:
        class _Eval(BaseCallback):
            def _on_step(self) -> bool:
                if self.num_timesteps % curriculum.eval_every:
                    return True
                result = judge(self.model)
                result.update(
                    phase=phase, step=self.num_timesteps, wall_s=round(time.time() - started, 1)
                )
                record["history"].append(result)
                with open(out / "log.jsonl", "a") as log:
                    log.write(json.dumps(result) + "\n")
                if phase == "phase2":
                    self.model.save(out / "last.zip")
                    best = record["best"]
                    if best is None or (result["success_rate"], result["mean_return"]) > (
                        best["success_rate"],
                        best["mean_return"],
                    ):
                        record["best"] = result
                        self.model.save(out / "best.zip")
                return result["success_rate"] < target

        return _Eval()

    if resume is None:
        env1 = HoldGripper(
            make_env(PLACING_SIM.name, seed=seed), curriculum, config.gamma, config.reward_scale
        )
        model = make_sac(env1)
        model.learning_starts = min(model.learning_starts, 200)
        record["phase1_demos"] = fill_with_demos(model, env1, curriculum, seed + 50_000)
        judge1 = lambda m: evaluate_reach(m, curriculum, config.eval_episodes)  # noqa: E731
        model.learn(phase1, callback=callback("phase1", judge1, curriculum.phase1_target))
        model.save(out / "phase1.zip")
        resume = out / "phase1.zip"
        record["phase1_steps"] = int(model.num_timesteps)
    env2 = shaped_env()
    lr = curriculum.phase2_learning_rate
    model = SAC.load(  # fresh replay buffer
        resume,
        env=env2,
        device="cpu",
        custom_objects={"learning_rate": lr, "lr_schedule": lambda _: lr},
    )
    model.learning_starts = 0  # act with the phase-1 policy from the first step
    if curriculum.phase2_ent_coef is not None:  # fixed: its optimizer stays (zips load as usual)
        with th.no_grad():
            model.log_ent_coef.fill_(float(np.log(curriculum.phase2_ent_coef)))
        for group in model.ent_coef_optimizer.param_groups:
            group["lr"] = 0.0
    record["phase2_demos"] = fill_with_demos(
        model,
        env2,
        curriculum,
        seed + 60_000,
        curriculum.phase2_demo_episodes,
        curriculum.demo_early_release,
    )
    budget = max(min(curriculum.phase2_steps, total - int(model.num_timesteps)), 1)
    judge2 = lambda m: evaluate(m, config.eval_episodes)  # noqa: E731
    model.learn(
        budget,
        callback=callback("phase2", judge2, config.target_success or 1.0),
        reset_num_timesteps=False,
        progress_bar=True,
    )
    if record["best"] is None:
        record["best"] = evaluate(model, config.eval_episodes)
        model.save(out / "best.zip")
    return model, record

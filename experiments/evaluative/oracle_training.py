"""Training the SAC oracles that act as synthetic humans (``dualguide train-oracle``).

The oracle is a plain SB3 SAC trained on the task env. Reaching-Sim and Placing-Sim train
on a shaped reward of their own (the task reward is sparse): potential-based shaping
F = gamma Phi(s') - Phi(s) (Ng et al. 1999, which keeps the optimal policy), with

- Reaching-Sim: Phi(s) = -(distance from the gripper to the target area) / step size;
- Placing-Sim: Phi(s) = -(horizontal distance to the hoop's centre + height missing to
  clear the no-entry zone) / step size while the ball is held, 0 after release; the
  task's +1 / -1 release outcome is scaled by ``reward_scale`` = 10 so it dominates.

Lunar-Lander trains on the task reward (rl-zoo hyperparameters). Shaping changes Q* by
-Phi(s), the same for every action in a state, so the EF oracle's comparison of Q*(s, a)
with Q*(s, a*) keeps its order; only the size of the (1 - alpha)|Q*(s, a*)| margin moves.
Evaluation (and the quality figures in BENCHMARKS.md) always uses the task's own reward.

Placing-Sim trains with SAC from demonstrations (experiments/evaluative/placing_oracle.py and
sacfd.py): scripted goal-seeking demonstrations in a separate buffer that makes up a fixed
share of every minibatch, a Q-filtered behaviour-cloning term in the actor's loss, and
pretraining on the demos before the online steps. The earlier two-phase curriculum
(experiments/evaluative/placing_curriculum.py: gripper held, then released) stays available by
passing a ``PlacingCurriculum`` as ``curriculum`` (``resume`` then starts at its phase 2).
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th

from learners.evaluative.config import check_task, sac_kwargs
from learners.evaluative.tasks import make_env
from learners.evaluative.teachers import oracle_path
from sim.catalog import LUNAR_LANDER, PLACING_SIM, REACHING_SIM


@dataclass(frozen=True)
class OracleConfig:
    """SAC hyperparameters of an oracle and the quality at which training stops.

    total_steps: most env steps to train.
    eval_every / eval_episodes: evaluation of the deterministic policy (task reward).
    eval_max_steps: an evaluation episode still running after this many steps counts as a
        failure (None: the task's horizon); keeps evaluations cheap on a 1000-step horizon.
    target_return / target_success: stop once an evaluation reaches either (None for both:
        train the whole budget; the best evaluation is kept as ``best.zip``).
    reward_scale: factor on the task reward while training.
    shaped: add the task's potential-based shaping (False: the sparse task reward alone).
    task_rules: the task rules the oracle trains and is evaluated on (``sim.base.TASK_RULES``).
    wide_starts: the share of training episodes that start at a uniform point of the
        boundary P outside the target area instead of the task's own start (Reaching-Sim
        only; :class:`WideStarts`); evaluations keep the task's start.
    The other fields are SB3 SAC's.
    """

    total_steps: int
    net_arch: tuple[int, ...] = (256, 256)
    learning_rate: float = 7.3e-4
    batch_size: int = 256
    buffer_size: int = 1_000_000
    learning_starts: int = 10_000
    tau: float = 0.01
    gamma: float = 0.99
    gradient_steps: int = 1
    eval_every: int = 20_000
    eval_episodes: int = 20
    eval_max_steps: int | None = None
    target_return: float | None = None
    target_success: float | None = None
    reward_scale: float = 1.0
    shaped: bool = True
    task_rules: str = "appendix"
    wide_starts: float = 0.0


# The robot tasks' oracles: a faster learning rate, a short warm-up and frequent evaluations.
_ROBOT_ORACLE: dict[str, Any] = dict(
    learning_rate=1e-3, learning_starts=1_000, tau=0.005, eval_every=2_500
)
#: Each task's oracle (the experiments' part of its profile, keyed by the task's name).
ORACLE_PRESETS: dict[str, OracleConfig] = {
    # rl-zoo's LunarLanderContinuous SAC (lr 7.3e-4, batch 256, tau 0.01, 10k warm-up).
    LUNAR_LANDER.name: OracleConfig(total_steps=400_000, target_return=250.0),
    REACHING_SIM.name: OracleConfig(
        total_steps=30_000,
        net_arch=(128, 128),
        buffer_size=100_000,
        target_success=0.98,
        **_ROBOT_ORACLE,
    ),
    PLACING_SIM.name: OracleConfig(
        total_steps=60_000,
        net_arch=(256, 256),
        buffer_size=200_000,
        eval_episodes=10,
        target_success=0.9,
        reward_scale=10.0,
        **_ROBOT_ORACLE,
    ),
}


# The authors' oracles (DESIGN.md "Their oracles"): SAC on the sparse task reward (10 per
# success on Reaching, 100 on Placing), no shaping, the learner's nets (Table 4: [64, 64]
# Reaching, [128, 128] Placing) and training settings (lr 7.5e-4, batch 512, tau 0.01,
# learning_starts 0, one gradient step, automatic entropy), 150,000 steps on their task
# rules, with no early stop at the first good evaluation.
_AUTHORS_ORACLE = dict(
    total_steps=150_000,
    learning_rate=7.5e-4,
    batch_size=512,
    buffer_size=1_000_000,
    learning_starts=0,
    tau=0.01,
    gradient_steps=1,
    eval_every=5_000,
    eval_episodes=20,
    eval_max_steps=200,
    shaped=False,
    task_rules="authors",
)
AUTHORS_ORACLE_PRESETS: dict[str, OracleConfig] = {
    REACHING_SIM.name: OracleConfig(net_arch=(64, 64), reward_scale=10.0, **_AUTHORS_ORACLE),
    PLACING_SIM.name: OracleConfig(net_arch=(128, 128), reward_scale=100.0, **_AUTHORS_ORACLE),
}


def _reaching_potential(base: Any, state: np.ndarray) -> float:
    """Reaching-Sim: -(distance from the gripper to the target area) / step size."""
    lay = base.layout
    dx = max(lay.red_x - state[0], 0.0, state[0] - lay.green_x)
    dy = max(lay.blue_y - state[1], 0.0, state[1] - lay.black_y)
    return -float(np.hypot(dx, dy)) / base.step_size


def _placing_potential(base: Any, state: np.ndarray) -> float:
    """Placing-Sim: -(horizontal distance to the hoop + height missing to clear its zone)
    / step size while the ball is held, 0 after release."""
    if state[3] <= 0.0:  # released
        return 0.0
    lay = base.layout
    hx, hy, _ = lay.hoop_centre
    horizontal = float(np.hypot(state[0] - hx, state[1] - hy))
    clear = lay.hoop_top + lay.zone_clearance + 0.02
    missing = max(0.0, clear - float(state[2]))
    return -(horizontal + missing) / base.step_size


#: Each shaped task's potential Phi(base env, state); a task without one trains unshaped.
POTENTIALS: dict[str, Callable[[Any, np.ndarray], float]] = {
    REACHING_SIM.name: _reaching_potential,
    PLACING_SIM.name: _placing_potential,
}


class PotentialShaping(gym.Wrapper):
    """Adds gamma Phi(s') - Phi(s) to the (scaled) task reward; Phi is per task (and 0
    everywhere with ``shaped=False``: the scaled task reward alone)."""

    def __init__(
        self, env: gym.Env, task: str, gamma: float, reward_scale: float, shaped: bool = True
    ) -> None:
        super().__init__(env)
        self.task, self.gamma, self.reward_scale = task, gamma, reward_scale
        self.shaped = shaped
        self._phi = 0.0

    def potential(self, state: np.ndarray) -> float:
        """Phi(s) of the task (0 where the task is not shaped)."""
        phi = POTENTIALS.get(self.task)
        if not self.shaped or phi is None:
            return 0.0
        return phi(self.env.unwrapped, state)

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._phi = self.potential(obs)
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        phi_next = 0.0 if terminated else self.potential(obs)
        shaped = self.reward_scale * float(reward) + self.gamma * phi_next - self._phi
        self._phi = phi_next
        return obs, shaped, terminated, truncated, info


class WideStarts(gym.Wrapper):
    """Starts a ``share`` of episodes at a uniform point of Reaching-Sim's boundary P outside
    the target area (the arm placed there at rest), the others at the task's start.

    Why: the authors' start barely varies, so an oracle trained from it sees one corridor
    from the start to the target, while the learners it labels wander off it early on. The
    episode is the task's in everything else (reward, horizon, rules)."""

    def __init__(self, env: gym.Env, share: float, seed: int) -> None:
        super().__init__(env)
        if not 0.0 <= share <= 1.0:
            raise ValueError(f"wide_starts must be within [0, 1], got {share}")
        if not hasattr(env.unwrapped, "layout") or not hasattr(env.unwrapped.layout, "in_target"):
            raise ValueError("wide starts exist for Reaching-Sim only")
        self.share = float(share)
        self._rng = np.random.default_rng(seed + 7919)

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        if self.share and self._rng.random() < self.share:
            base = self.env.unwrapped
            lay = base.layout
            while True:
                point = self._rng.uniform(lay.workspace_low, lay.workspace_high)
                if not lay.in_target(point):
                    break
            obs = base.place(point)
        return obs, info


def evaluate_oracle(
    model: Any,
    task: str,
    episodes: int,
    seed: int = 100_000,
    rules: str = "appendix",
    max_steps: int | None = None,
) -> dict[str, float]:
    """Mean return, its sd, success rate and mean steps of a success of the deterministic
    policy (task reward, on the given task rules)."""
    env = make_env(task, rules=rules)
    returns, successes, success_steps = [], 0, []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        total, done, info, steps = 0.0, False, {}, 0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            steps += 1
            done = terminated or truncated or (max_steps is not None and steps >= max_steps)
        returns.append(total)
        if info.get("is_success", False):
            successes += 1
            success_steps.append(steps)
    env.close()
    return {
        "mean_return": float(np.mean(returns)),
        "sd_return": float(np.std(returns)),
        "success_rate": successes / episodes,
        "mean_success_steps": float(np.mean(success_steps)) if success_steps else None,
        "episodes": episodes,
    }


def _reached(config: OracleConfig, result: dict[str, float]) -> bool:
    if config.target_return is not None and result["mean_return"] >= config.target_return:
        return True
    return config.target_success is not None and result["success_rate"] >= config.target_success


def _better(a: dict[str, float], b: dict[str, float] | None) -> bool:
    """Whether evaluation ``a`` beats ``b``: success rate, then return, then fewer steps to
    a success; a tie goes to ``a``, the later one (trained longer)."""
    if b is None:
        return True

    def key(r: dict[str, float]) -> tuple[float, float, float]:
        steps = r.get("mean_success_steps")
        return (r["success_rate"], r["mean_return"], -(steps if steps is not None else 1e9))

    return key(a) >= key(b)


def train_oracle(
    task: str,
    out_dir: str | Path,
    config: OracleConfig | None = None,
    seed: int = 0,
    resume: str | Path | None = None,
    ship: bool = False,
    curriculum: Any = None,
) -> dict[str, Any]:
    """Train an oracle; keeps ``best.zip``/``last.zip`` and ``log.jsonl`` in ``out_dir``.

    resume: an SB3 SAC zip to continue from (its replay buffer is not kept: a fresh one
    fills during ``learning_starts``). ship: copy the best into the repository's oracle
    folder with a provenance JSON beside it. curriculum: Placing-Sim's training settings, a
    ``PlacingSACfD`` (default ``PLACING_SACFD``) or the older ``PlacingCurriculum``.
    """
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    check_task(task)
    config = config or ORACLE_PRESETS[task]
    th.set_num_threads(1)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    def shaped_env() -> gym.Env:
        env = make_env(task, seed=seed, rules=config.task_rules)
        if config.wide_starts:
            env = WideStarts(env, config.wide_starts, seed)
        return PotentialShaping(env, task, config.gamma, config.reward_scale, config.shaped)

    def make_sac(env: gym.Env) -> Any:
        return SAC(
            "MlpPolicy",
            env,
            **sac_kwargs(config, seed),
        )

    if task == PLACING_SIM.name and config.shaped:  # SAC from demonstrations (module doc)
        from experiments.evaluative.placing_curriculum import PlacingCurriculum, run_curriculum
        from experiments.evaluative.placing_oracle import PLACING_SACFD, run_sacfd

        def judge(model: Any, episodes: int) -> dict[str, float]:
            return evaluate_oracle(model, task, episodes)

        if isinstance(curriculum, PlacingCurriculum):
            model, record = run_curriculum(
                config, out, seed, make_sac, shaped_env, judge, resume, curriculum
            )
        else:
            if resume is not None:
                raise ValueError("placing-sim's SACfD training starts afresh: drop --resume")
            settings = curriculum or PLACING_SACFD
            model, record = run_sacfd(
                config, out, seed, sac_kwargs(config, seed), shaped_env, judge, settings
            )
        return _finish(task, seed, resume, config, model, record, out, ship)
    env = shaped_env()
    record: dict[str, Any] = {"best": None, "history": []}
    buffer = out / "last_buffer.pkl"
    packed = buffer.with_name(buffer.name + ".gz")  # a committed training state (gzipped)
    if packed.exists() and not buffer.exists():
        import gzip

        with gzip.open(packed, "rb") as src, open(buffer, "wb") as dst:
            shutil.copyfileobj(src, dst)
    if resume is None and (out / "last.zip").exists() and buffer.exists():
        resume = out / "last.zip"  # an interrupted run continues where it last saved
    if resume is not None:
        model = SAC.load(resume, env=env, device="cpu")
        if Path(resume).resolve() == (out / "last.zip").resolve() and buffer.exists():
            model.load_replay_buffer(buffer)
            record["history"] = _read_log(out / "log.jsonl")
            for past in record["history"]:
                if _better(past, record["best"]):
                    record["best"] = past
    else:
        model = make_sac(env)
    started = time.time()

    def judge() -> dict[str, float]:
        return evaluate_oracle(
            model,
            task,
            config.eval_episodes,
            rules=config.task_rules,
            max_steps=config.eval_max_steps,
        )

    class _Eval(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % config.eval_every:
                return True
            result = judge()
            result.update(step=self.num_timesteps, wall_s=round(time.time() - started, 1))
            record["history"].append(result)
            with open(out / "log.jsonl", "a") as log:
                log.write(json.dumps(result) + "\n")
            if _better(result, record["best"]):
                record["best"] = result
                self.model.save(out / "best.zip")
            # last.zip and its replay buffer: what a resumed run continues from
            self.model.save(out / "last.zip")
            self.model.save_replay_buffer(buffer)
            return not _reached(config, result)

    remaining = config.total_steps - int(model.num_timesteps)
    if remaining > 0:
        model.learn(remaining, callback=_Eval(), progress_bar=True, reset_num_timesteps=False)
    if record["best"] is None:  # budget below one evaluation period
        record["best"] = judge()
        model.save(out / "best.zip")
    return _finish(task, seed, resume, config, model, record, out, ship)


def _read_log(path: Path) -> list[dict[str, Any]]:
    """The evaluations a training run logged so far (``log.jsonl``), oldest first."""
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _finish(
    task: str,
    seed: int,
    resume: str | Path | None,
    config: OracleConfig,
    model: Any,
    record: dict[str, Any],
    out: Path,
    ship: bool,
) -> dict[str, Any]:
    """Write ``provenance.json`` (and ship the best oracle when asked)."""
    provenance = {
        "task": task,
        "seed": seed,
        "resumed_from": str(resume) if resume else None,
        "config": asdict(config),
        "trained_steps": int(model.num_timesteps),
        "best": record["best"],
    }
    keys = ("curriculum", "phase1_demos", "phase2_demos", "sacfd", "demos", "pretrain_s")
    provenance.update({k: record[k] for k in keys if k in record})
    (out / "provenance.json").write_text(json.dumps(provenance, indent=2))
    if ship:
        ship_oracle(task, out / "best.zip", provenance)
    return provenance


def ship_oracle(task: str, model_zip: str | Path, provenance: dict[str, Any]) -> Path:
    """Copy an oracle into ``learners/evaluative/oracles/`` with its provenance JSON."""
    target = oracle_path(task, provenance.get("config", {}).get("task_rules", "appendix"))
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(model_zip, target)
    target.with_suffix(".json").write_text(json.dumps(provenance, indent=2) + "\n")
    return target

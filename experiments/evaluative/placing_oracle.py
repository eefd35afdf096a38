"""Training the Placing-Sim oracle with SAC from demonstrations (``train-oracle --task placing-sim``).

Why: plain SAC on the shaped reward never released the ball (17.5k steps, 0/10), and the
two-phase curriculum of ``placing_curriculum`` (buffers warm-started with the scripted
controller) peaked at 0.4 of 10 episodes early in phase 2 and then drifted away, the fresh
online data swamping the demos (best 0.35 of 20). Here the demonstrations stay:

1. ``demo_episodes`` episodes of the scripted goal-seeking controller
   (``placing_curriculum.scripted_action``: rise above the no-entry zone, go over the hoop,
   release; noisy motion; a share ``demo_early_release`` drops the ball on the way to show
   the -1) go into SACfD's separate demo buffer, with the oracle's usual training reward
   (task reward x ``reward_scale`` + ``PotentialShaping``);
2. ``SACfD.pretrain``: behaviour cloning of the actor, then critic updates with the actor
   held, on the demos alone;
3. online SACfD on the real Placing-Sim: ``demo_share`` of every minibatch from the demos,
   the BC term (``bc_weight``; Q-filter optional, off by default) in the actor's loss, for
   ``steps`` env steps, evaluating the deterministic policy (task reward) every
   ``eval_every`` steps and keeping the best as ``best.zip``.

The appendix's curriculum (gripper held, then released) is not used: the demos already
show where to release.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback

from experiments.evaluative.placing_curriculum import (
    PLACING_CURRICULUM,
    ScriptedDemos,
    fill_with_demos,
)
from experiments.evaluative.sacfd import SACfD


@dataclass(frozen=True)
class PlacingSACfD(ScriptedDemos):
    """Settings of the Placing-Sim oracle's SACfD training (see the module doc).

    steps: online env steps (capped by the oracle config's ``total_steps``).
    demo_episodes / demo_noise / demo_early_release: the scripted demonstrations
    (:class:`ScriptedDemos`).
    demo_share: share of each minibatch from the demo buffer.
    bc_weight / q_filter: the behaviour-cloning term of the actor's loss. Measured (10-episode
    checks, Q-filtered, seed 0): weight 1.0 lost the release at 500-1000 online steps, 20.0
    never got it back (0/10 to 4k steps), 5.0 dipped at 500 and held 10/10 from 1.5k on. The
    Q-filter then failed on seeds 1 and 2 (0/10 from 1k to 4k steps: where a noisy critic
    rates holding above the demo's release it switches the cloning off exactly there), while
    weight 5.0 without it held 10/10 at every check on seeds 0, 1 and 2; so the filter is off
    by default (departure from Nair et al.: the demonstrator here is near-optimal).
    bc_pretrain_steps / critic_pretrain_steps: gradient steps on the demos before env steps
    (behaviour cloning of the actor, then the critics with the actor held).
    learning_starts: online env steps (policy actions, not random) before updates resume.
    ent_coef: SB3's ``ent_coef`` ("auto_0.1": automatic, starting at 0.1).
    eval_every / eval_episodes: checks of the deterministic policy (task reward).
    select_after: online env steps before a check may become ``best.zip`` (or stop the run
    at the oracle config's ``target_success``): the shipped critic must have seen the
    policy's own (non-demo) actions, which the EF rule judges, not only the demos.
    """

    demo_episodes: int = 200
    demo_early_release: float = 0.2
    steps: int = 10_000
    demo_share: float = 0.25
    bc_weight: float = 5.0
    q_filter: bool = False
    bc_pretrain_steps: int = 3_000
    critic_pretrain_steps: int = 2_000
    learning_starts: int = 200
    ent_coef: str | float = "auto_0.1"
    eval_every: int = 500
    eval_episodes: int = 10
    select_after: int = 3_000


PLACING_SACFD = PlacingSACfD()


def run_sacfd(
    config: Any,
    out: Path,
    seed: int,
    sac_kwargs: dict[str, Any],
    shaped_env: Callable[[], gym.Env],
    evaluate: Callable[[Any, int], dict[str, float]],
    settings: PlacingSACfD = PLACING_SACFD,
    progress: bool = True,
) -> tuple[Any, dict[str, Any]]:
    """Demos, pretraining, online SACfD; returns the model and a record (best, history).

    progress: show SB3's progress bar over the online steps.
    """
    env = shaped_env()
    kwargs = {**sac_kwargs, "learning_starts": settings.learning_starts}
    kwargs["ent_coef"] = settings.ent_coef
    model = SACfD(
        "MlpPolicy",
        env,
        demo_share=settings.demo_share,
        bc_weight=settings.bc_weight,
        q_filter=settings.q_filter,
        **kwargs,
    )
    demo = ReplayBuffer(200_000, env.observation_space, env.action_space, device="cpu", n_envs=1)
    curriculum = replace(PLACING_CURRICULUM, demo_noise=settings.demo_noise)
    demos = fill_with_demos(
        SimpleNamespace(replay_buffer=demo),
        env,
        curriculum,
        seed + 60_000,
        settings.demo_episodes,
        settings.demo_early_release,
    )
    model.set_demos(demo)
    started = time.time()
    model.pretrain(settings.bc_pretrain_steps, settings.critic_pretrain_steps)
    record: dict[str, Any] = {
        "best": None,
        "history": [],
        "sacfd": asdict(settings),
        "demos": {**demos, "transitions": int(demo.size())},
        "pretrain_s": round(time.time() - started, 1),
    }

    def check(step: int) -> bool:
        result = evaluate(model, settings.eval_episodes)
        result.update(step=step, wall_s=round(time.time() - started, 1), **model.last_bc)
        record["history"].append(result)
        with open(out / "log.jsonl", "a") as log:
            log.write(json.dumps(result) + "\n")
        model.save(out / "last.zip")
        if step < settings.select_after and step < budget:
            return True
        best = record["best"]
        if best is None or (result["success_rate"], result["mean_return"]) > (
            best["success_rate"],
            best["mean_return"],
        ):
            record["best"] = result
            model.save(out / "best.zip")
        return result["success_rate"] < (config.target_success or 1.0)

    class _Eval(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % settings.eval_every:
                return True
            return check(self.num_timesteps)

    budget = max(min(settings.steps, config.total_steps), 1)
    if check(0):
        model.learn(budget, callback=_Eval(), progress_bar=progress)
    if record["best"] is None:  # stopped before select_after (budget below a check period)
        check(budget)
    return model, record

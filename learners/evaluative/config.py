"""Hyperparameters of the evaluative-feedback learners: Table 4 presets and small CPU presets.

``PRESETS[task]`` are the appendix's Table 4 values; ``CPU_PRESETS[name]`` are the reduced
budgets this project's sweeps run on a 2-core CPU (every reduction is visible in the fields
and repeated next to the figures in RESULTS.md).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

TASKS = ("lunar-lander", "reaching-sim", "placing-sim")
ALGOS = ("dref", "ef-100", "ef-50", "ef-25", "sac")


class ConfigError(ValueError):
    """A configuration value or name that the evaluative learners do not accept."""


@dataclass(frozen=True)
class EvaluativeConfig:
    """Hyperparameters of SAC with a human critic (appendix Table 4).

    total_steps: training environment steps (Table 4 "training steps").
    learning_rate: Adam learning rate of actor, critics and human critic.
    buffer_size: replay buffer capacity.
    batch_size: minibatch size of every gradient step.
    gradient_steps: gradient steps after every environment step.
    net_arch: hidden layers of actor and SAC critics.
    human_net_arch: hidden layers of the human critic H(s, a) (None: same as net_arch).
    learning_starts: environment steps with random actions before training starts.
    lambda_h: human feedback loss weight (Eq. 3): the actor maximises
        (Q + lambda_h * H) / (1 + lambda_h), i.e. 0.1 Q + 0.9 H for lambda_h = 9.
    rank_threshold: DREF's k: ask when the current abstract state's UCB rank <= k.
    ucb_c: DREF's exploration constant c in UCB(g) = aRPE(g) + c sqrt(2N / (n(g) + 1)).
    tau, gamma, ent_coef: SAC's usual parameters (gamma = 0.99 as in appendix section 1).
    torch_threads: torch intra-op threads (1: these machines are shared).
    """

    total_steps: int
    learning_rate: float = 7.5e-4
    buffer_size: int = 1_000_000
    batch_size: int = 512
    gradient_steps: int = 8
    net_arch: tuple[int, ...] = (400, 300)
    human_net_arch: tuple[int, ...] | None = None
    learning_starts: int = 1000
    lambda_h: float = 9.0
    rank_threshold: int = 60
    ucb_c: float = 0.2
    tau: float = 0.005
    gamma: float = 0.99
    ent_coef: str | float = "auto"
    torch_threads: int = 1
    extra: dict[str, Any] = field(default_factory=dict)

    def replace(self, **overrides: Any) -> EvaluativeConfig:
        """A copy with some fields changed; unknown names raise :class:`ConfigError`."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ConfigError(
                f"unknown EvaluativeConfig field(s) {unknown}; known: {sorted(names)}"
            )
        for key in ("net_arch", "human_net_arch"):
            if overrides.get(key) is not None:
                overrides[key] = tuple(int(x) for x in overrides[key])
        return dataclasses.replace(self, **overrides)

    def to_dict(self) -> dict[str, Any]:
        """Plain values, for checkpoints and summary files."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EvaluativeConfig:
        """Inverse of :meth:`to_dict`."""
        data = dict(data)
        for key in ("net_arch", "human_net_arch"):
            if data.get(key) is not None:
                data[key] = tuple(data[key])
        return cls(**data)


# Table 4 of the appendix. learning_starts, tau and ent_coef are not in the table (SB3-style
# defaults, documented here); rank_threshold and ucb_c per task from Table 4 / DESIGN.md.
LUNAR_LANDER = EvaluativeConfig(
    total_steps=150_000, net_arch=(400, 300), rank_threshold=60, ucb_c=0.2
)
REACHING_SIM = EvaluativeConfig(
    total_steps=100_000, net_arch=(64, 64), rank_threshold=2, ucb_c=0.1, learning_starts=500
)
PLACING_SIM = EvaluativeConfig(
    total_steps=100_000, net_arch=(128, 128), rank_threshold=4, ucb_c=0.2, learning_starts=500
)

PRESETS: dict[str, EvaluativeConfig] = {
    "lunar-lander": LUNAR_LANDER,
    "reaching-sim": REACHING_SIM,
    "placing-sim": PLACING_SIM,
}

# Reduced budgets for sweeps on a shared 2-core CPU. What is reduced against Table 4:
# training steps, gradient steps (8 -> 1), batch (512 -> 128/256), Lunar-Lander's nets
# ([400, 300] -> [64, 64]). Learning rate, lambda, k and c stay at Table 4.
LUNAR_LANDER_CPU = LUNAR_LANDER.replace(
    total_steps=20_000, net_arch=(64, 64), batch_size=128, gradient_steps=1, buffer_size=100_000
)
REACHING_SIM_CPU = REACHING_SIM.replace(
    total_steps=3_000, batch_size=128, gradient_steps=1, buffer_size=100_000, learning_starts=200
)
PLACING_SIM_CPU = PLACING_SIM.replace(
    total_steps=3_000, batch_size=128, gradient_steps=1, buffer_size=100_000, learning_starts=200
)

CPU_PRESETS: dict[str, EvaluativeConfig] = {
    "lunar-lander-cpu": LUNAR_LANDER_CPU,
    "reaching-sim-cpu": REACHING_SIM_CPU,
    "placing-sim-cpu": PLACING_SIM_CPU,
}


def sac_kwargs(config: Any, seed: int) -> dict[str, Any]:
    """SB3 ``SAC`` keyword arguments shared by the learner, the oracles and the speed bench.

    ``config`` is an :class:`EvaluativeConfig` or any object with the same SAC fields (the
    oracle's training config); one env step, one ``train()`` call, on the CPU.
    """
    return {
        "learning_rate": config.learning_rate,
        "buffer_size": config.buffer_size,
        "learning_starts": config.learning_starts,
        "batch_size": config.batch_size,
        "tau": config.tau,
        "gamma": config.gamma,
        "train_freq": 1,
        "gradient_steps": config.gradient_steps,
        "policy_kwargs": {"net_arch": list(config.net_arch)},
        "seed": seed,
        "device": "cpu",
        "verbose": 0,
    }


def check_task(task: str) -> str:
    """The task name if known, else a :class:`ConfigError` naming the known tasks."""
    if task not in TASKS:
        raise ConfigError(f"unknown task {task!r}; choose one of {', '.join(TASKS)}")
    return task


def check_algo(algo: str) -> str:
    """The algorithm name if known, else a :class:`ConfigError` naming the known ones."""
    if algo not in ALGOS:
        raise ConfigError(f"unknown algo {algo!r}; choose one of {', '.join(ALGOS)}")
    return algo


def resolve_preset(task: str, preset: str | None) -> EvaluativeConfig:
    """The named preset (Table 4 task name or a CPU preset name); None means PRESETS[task]."""
    check_task(task)
    name = preset or task
    if name in PRESETS:
        return PRESETS[name]
    if name in CPU_PRESETS:
        return CPU_PRESETS[name]
    known = sorted(PRESETS) + sorted(CPU_PRESETS)
    raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(known)}")

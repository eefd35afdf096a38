"""Hyperparameters of the evaluative-feedback learners: Table 4 presets and small CPU presets.

``PRESETS[task]`` are the appendix's Table 4 values; ``CPU_PRESETS[name]`` are the reduced
budgets this project's sweeps run on a 2-core CPU (every reduction is visible in the fields
and repeated next to the figures in RESULTS.md).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from learners import catalog, profiles
from learners.profiles import TaskProfile

TASKS = (*catalog.TASK_NAMES, *catalog.REAL_TASK_NAMES)
# (the real tasks, sim.real, run on a configured arm: Table 4's 1,250 / 2,500 steps)
# The report order (learners.catalog). Besides these, any ``ef-<p>`` with 0 < p <= 100 is an
# algorithm (EF asking with probability p %), and ``ef-match`` is EF at the rate the same
# task's, seed's and budget's DREF run measured (its rate is resolved by the sweep, see
# simulate.py).
ALGOS = catalog.EVALUATIVE_ALGOS
# The authors' feedback learners were paid 100 per success on Reaching and Placing (their
# env's reward_scale 100: every TAMER/DREF run logs per-step training rewards in {0, 100},
# DESIGN.md "What the authors' learners were really given"; each profile's
# ``authors_reward_scale``). ``reward_scale`` multiplies the task reward (1 per success)
# that the SAC critic learns from; logs and summaries stay in task units. Lunar-Lander is
# gymnasium's own reward.
AUTHORS_REWARD_SCALE: dict[str, float] = {
    p.name: p.authors_reward_scale
    for p in profiles.PROFILES.values()
    if p.authors_reward_scale is not None
}
DREF_STATES = ("after", "before")
ACTOR_OBJECTIVES = ("min-of-mix", "mix-of-mins")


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
    reward_scale: factor on the task reward that SAC's critic learns from (1 = the task's
        own reward; ``AUTHORS_REWARD_SCALE`` is the authors'). Logs and summaries stay in
        task units.
    query_probability: EF's p for ``ef-match`` (set by the sweep from the DREF run); None
        for every other algorithm (``ef-<p>`` carries p in its name).
    task_rules: ``appendix`` or ``authors``: the robot task's start, horizon, success and
        reward rules (``sim.base.TASK_RULES``; each task module documents them).
    scene_graph: ``appendix`` (Tables 1-3) or ``authors`` (Placing-Sim's 36-cell
        partition of the authors' code): the abstract state DREF counts and ranks.

    Where the appendix is silent the defaults follow the authors' code (DESIGN.md "Where
    the authors' code pins what the appendix leaves open"); the earlier behaviour of this
    project stays reachable for comparison:

    dref_state: ``after`` (authors): DREF's abstract state g = scene_graph(s_{t+1}, a_t),
        from the observation after the step; ``before``: scene_graph(s_t, a_t).
    dref_count_no_feedback: True (authors): an answered "no feedback" (h = 0) updates n(g),
        N and aRPE(g) like a feedback of 0; False: it leaves the state untouched.
    dref_rank_over_feedback: True (authors): the UCB rank counts only abstract states that
        have had feedback (n > 0); False: every state seen so far.
    actor_objective: ``min-of-mix`` (authors): the actor maximises
        min_i(w_Q Q_i + w_H H_i) over the twin pairs; ``mix-of-mins``:
        w_Q min_i Q_i + w_H min_i H_i.
    """

    total_steps: int
    learning_rate: float = 7.5e-4
    buffer_size: int = 1_000_000
    batch_size: int = 512
    gradient_steps: int = 8
    net_arch: tuple[int, ...] = (400, 300)
    human_net_arch: tuple[int, ...] | None = None
    learning_starts: int = 1000
    # written once, in the task's profile and the catalog (a condition's k, c, lambda):
    lambda_h: float = field(kw_only=True)
    rank_threshold: int = field(kw_only=True)
    ucb_c: float = field(kw_only=True)
    tau: float = 0.005
    gamma: float = 0.99
    ent_coef: str | float = "auto"
    torch_threads: int = 1
    reward_scale: float = 1.0
    query_probability: float | None = None
    task_rules: str = "appendix"
    scene_graph: str = "appendix"
    dref_state: str = "after"
    dref_count_no_feedback: bool = True
    dref_rank_over_feedback: bool = True
    actor_objective: str = "min-of-mix"
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.dref_state not in DREF_STATES:
            raise ConfigError(f"dref_state must be one of {DREF_STATES}, got {self.dref_state!r}")
        if self.actor_objective not in ACTOR_OBJECTIVES:
            raise ConfigError(
                f"actor_objective must be one of {ACTOR_OBJECTIVES}, got {self.actor_objective!r}"
            )
        for name in ("task_rules", "scene_graph"):
            if getattr(self, name) not in ("appendix", "authors"):
                raise ConfigError(
                    f"{name} must be 'appendix' or 'authors', got {getattr(self, name)!r}"
                )
        if not self.reward_scale > 0:
            raise ConfigError(f"reward_scale must be > 0, got {self.reward_scale}")
        p = self.query_probability
        if p is not None and not 0.0 <= p <= 1.0:
            raise ConfigError(f"query_probability must be in [0, 1], got {p}")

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
        if "dref_state" not in data:
            # Written before the authors' rules were the defaults: keep its behaviour.
            data.update(
                dref_state="before",
                dref_count_no_feedback=False,
                dref_rank_over_feedback=False,
                actor_objective="mix-of-mins",
            )
        return cls(**data)

    def with_earlier_rules(self) -> EvaluativeConfig:
        """This config with the project's rules before the authors' were followed."""
        return self.replace(
            dref_state="before",
            dref_count_no_feedback=False,
            dref_rank_over_feedback=False,
            actor_objective="mix-of-mins",
        )


# Table 4 of the appendix. learning_starts, tau and ent_coef are not in the table (SB3-style
# defaults, documented here); rank_threshold and ucb_c per task from Table 4 / DESIGN.md.
def _table4(task: TaskProfile) -> EvaluativeConfig:
    """Table 4's row of a task, from its profile (study conditions default to its k and c
    too; a real task's nets, k and c are its simulated twin's)."""
    return EvaluativeConfig(
        total_steps=task.train_steps,
        net_arch=task.net_arch,
        learning_starts=task.learning_starts,
        rank_threshold=task.dref_k,
        ucb_c=task.dref_c,
        lambda_h=catalog.LAMBDA_H,
    )


PRESETS: dict[str, EvaluativeConfig] = {p.name: _table4(p) for p in profiles.PROFILES.values()}
LUNAR_LANDER = PRESETS[profiles.LUNAR_LANDER_PROFILE.name]
REACHING_SIM = PRESETS[profiles.REACHING_SIM_PROFILE.name]
PLACING_SIM = PRESETS[profiles.PLACING_SIM_PROFILE.name]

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

# The 10k-step sweeps (RESULTS.md): the authors' training settings where their code pins
# them (tau 0.01, learning_starts 0, gradient_steps 1, batch 512), Table 4's learning rate,
# lambda, k, c and nets, except Lunar-Lander's nets ([400, 300] -> [64, 64], for CPU time).
# The reward scale is set by each sweep (scripts/fidelity_sweep.sh, scripts/authors_sweep.sh).
_AUTHORS_TRAINING = {
    "tau": 0.01,
    "learning_starts": 0,
    "gradient_steps": 1,
    "batch_size": 512,
    "buffer_size": 100_000,
}
CPU_PRESETS: dict[str, EvaluativeConfig] = {
    "lunar-lander-cpu": LUNAR_LANDER_CPU,
    "reaching-sim-cpu": REACHING_SIM_CPU,
    "placing-sim-cpu": PLACING_SIM_CPU,
    "lunar-lander-10k": LUNAR_LANDER.replace(
        total_steps=10_000, net_arch=(64, 64), **_AUTHORS_TRAINING
    ),
    "reaching-sim-10k": REACHING_SIM.replace(total_steps=10_000, **_AUTHORS_TRAINING),
    "placing-sim-10k": PLACING_SIM.replace(total_steps=10_000, **_AUTHORS_TRAINING),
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


def ef_probability(algo: str) -> float | None:
    """p of an ``ef-<p>`` name as a probability (``ef-1.6`` -> 0.016); None otherwise."""
    percent = catalog.ef_percent(algo)
    return None if percent is None else percent / 100.0


def check_algo(algo: str) -> str:
    """The algorithm name if known, else a :class:`ConfigError` naming the known ones."""
    try:
        return catalog.check_algo(catalog.EVALUATIVE, algo)
    except catalog.UnknownAlgorithm as exc:
        raise ConfigError(str(exc)) from None


def algo_order(algo: str) -> tuple[int, float]:
    """Sort key of algorithms in reports: ALGOS' order, then other EF rates, high first."""
    if algo in ALGOS:
        return (ALGOS.index(algo), 0.0)
    p = ef_probability(algo)
    return (len(ALGOS), -(p or 0.0))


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

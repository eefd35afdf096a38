"""The learners' profile of each task: one row per task, keyed by its ``sim.catalog`` entry.

What the learners, the experiments and the study server need of a task, in one place, as
rl-zoo keeps one row per environment: the evaluative presets of Table 4 (training steps,
nets, DREF's k and c), the preference presets of Table 5 (query budget, queries per
dimension, fragment length, pool horizon and mix, features and the oracle's weights),
the budgets of a human study, the scale of the authors' rewards and the instructions a
participant reads. Readers look values up here (``profile(task).dref_k``), never through
branches on a task's name; a new task is one new row here and one entry in
:mod:`sim.catalog` (plus its env module).

Importable without torch or the simulators (it imports only :mod:`sim.catalog`), so the
catalog's condition parameters and the web process read the same rows.

The real tasks (Reaching-Real, Placing-Real) take their simulated twin's row with their
own budgets (Table 4: 1,250 / 2,500 training steps; Table 5: 30 queries, 6 / 10 queries
per dimension) and instructions.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

from sim import catalog
from sim.catalog import TaskEntry, scene_graph_names


@dataclass(frozen=True)
class TaskProfile:
    """One task as the learners see it (its sim part is ``entry``).

    entry: the task's ``sim.catalog`` entry (name, title, scene graph, env class).

    train_steps: Table 4's training steps (the evaluative preset's ``total_steps``).
    net_arch: Table 4's hidden layers of the actor and critics.
    learning_starts: steps of random actions before training (not in Table 4).
    dref_k, dref_c: DREF's rank threshold k and UCB constant c (Table 4).
    study_steps: training steps of one evaluative trial of a human study (Table 4's
        human-study budget; Lunar-Lander was not in the human studies and reuses
        Reaching's 1,250, a choice).
    authors_reward_scale: the reward per success the authors' feedback learners were paid
        (DESIGN.md "What the authors' learners were really given"); None where they ran no
        such learner.
    sweep_reward_scale: the reward per success of this project's 10k sweep on the appendix
        rules (``scripts/fidelity_sweep.sh``: the units of the authors' plotting files).
    paper_rate: the rate (percent) of the authors' EF run at DREF's final query rate
        (the paper's figures; None for a task they did not run so).
    exact_teacher: whether the task has an exact optimal Q (Reaching-Sim: the grid's
        steps to go, ``learners.evaluative.exact``) besides its SAC oracle.
    oracle_rollout_cap: most policy steps of one Monte-Carlo rollout when checking the
        oracle (its horizon where episodes are long).

    study_queries: queries of one preference trial of a human study (Table 5).
    queries_per_dimension: DRPL's queries on one feature dimension before the next.
    fragment_length: steps of a ``random_fragment`` / DRPL fragment (this project's
        choice; the appendix is silent).
    pool_horizon: steps per pooled trajectory at most (this project's choice).
    segments: DRPL-SS's shortest and longest scene-graph segment.
    pool_mix: the pool's collection policy -> fraction of its episodes.
    features: the preference features' names (scene-graph predicates, then derived ones).
    true_theta: the preference oracle's weights on ``features`` (normalised on use).
    goal: how the pool's goal-seeking policies move (``learners.preference.goals``):
        ``heuristic`` (gymnasium's heuristic lander), ``target-area`` (axis-aligned legs
        into Reaching's target), ``hoop`` (over the no-entry zone to above the hoop).

    instructions: the appendix's task description shown in a study's instructions.
    """

    entry: TaskEntry
    train_steps: int
    net_arch: tuple[int, ...]
    dref_k: int
    dref_c: float
    study_steps: int
    study_queries: int
    fragment_length: int
    pool_horizon: int
    segments: tuple[int, int]
    pool_mix: Mapping[str, float]
    features: tuple[str, ...]
    true_theta: tuple[float, ...]
    goal: str
    instructions: str
    learning_starts: int = 1000
    authors_reward_scale: float | None = None
    sweep_reward_scale: float = 1.0
    paper_rate: float | None = None
    exact_teacher: bool = False
    oracle_rollout_cap: int = 200
    queries_per_dimension: int = 10

    def __post_init__(self) -> None:
        if len(self.true_theta) != len(self.features):
            raise ValueError(
                f"{self.entry.name}: {len(self.true_theta)} oracle weights for "
                f"{len(self.features)} features"
            )
        if abs(sum(self.pool_mix.values()) - 1.0) > 1e-9:
            raise ValueError(f"{self.entry.name}: the pool mix does not sum to 1")

    @property
    def name(self) -> str:
        """The task's id (``sim.make`` takes it)."""
        return self.entry.name

    @property
    def title(self) -> str:
        """How pages name the task."""
        return self.entry.title


LUNAR_LANDER_PROFILE = TaskProfile(
    catalog.LUNAR_LANDER,
    train_steps=150_000,
    net_arch=(400, 300),
    dref_k=60,
    dref_c=0.2,
    study_steps=1250,
    study_queries=60,
    fragment_length=25,
    pool_horizon=400,
    segments=(5, 60),
    pool_mix={"random": 0.3, "biased": 0.3, "scripted": 0.4},
    # above(lander, pad), upright(lander), on(mainEngine), both legs' contact, fast(lander)
    features=scene_graph_names(catalog.LUNAR_LANDER.name, 4, 5, 6, 9, 10, 11),
    # Land on the pad, upright, on both legs, slowly; the main engine costs fuel.
    true_theta=(0.41, 0.27, -0.13, 0.36, 0.32, -0.52),
    goal="heuristic",
    instructions="Lunar-Lander: The goal is to teach the lander to land softly between "
    "the two flags.",
    authors_reward_scale=1.0,  # gymnasium's own reward
    paper_rate=6.2,
    oracle_rollout_cap=1000,  # its horizon
)
REACHING_SIM_PROFILE = TaskProfile(
    catalog.REACHING_SIM,
    train_steps=100_000,
    net_arch=(64, 64),
    learning_starts=500,
    dref_k=2,
    dref_c=0.1,
    study_steps=1250,
    study_queries=60,
    fragment_length=10,
    pool_horizon=50,  # 5 Hz decisions: 10 s of robot time per episode
    segments=(3, 25),
    pool_mix={"random": 0.25, "biased": 0.25, "scripted": 0.5},
    # Table 2's four lines, then the target area and effort
    features=(
        *scene_graph_names(catalog.REACHING_SIM.name),
        "inside(gripper, targetArea)",
        "moving(gripper)",
    ),
    # Reach the target area (the +1 region, which ends the episode). Every line predicate
    # costs, most on the start side (inFront(blueLine)) and far left, so that each step
    # outside the target costs (0 at most, in the far right corner) and the arrival pays:
    # reaching the target quickly is optimal under this reward, as under the task's.
    # Moving costs a little effort.
    true_theta=(-0.21, -0.06, -0.31, -0.04, 0.89, -0.12),
    goal="target-area",
    instructions="Reaching: The goal is to teach the robot to move its hand to the "
    "designated region on this table.",
    authors_reward_scale=100.0,
    sweep_reward_scale=2.5,
    paper_rate=1.6,
    exact_teacher=True,
)
PLACING_SIM_PROFILE = TaskProfile(
    catalog.PLACING_SIM,
    train_steps=100_000,
    net_arch=(128, 128),
    learning_starts=500,
    dref_k=4,
    dref_c=0.2,
    study_steps=2500,
    study_queries=70,
    fragment_length=12,
    pool_horizon=50,
    segments=(3, 25),
    pool_mix={"random": 0.3, "biased": 0.3, "scripted": 0.4},
    # Table 3's six predicates, then the release above the hoop
    features=(*scene_graph_names(catalog.PLACING_SIM.name), "release(ball, hoop)"),
    # Carry the ball over the hoop and release it there; carrying costs a little time
    # (inside(gripper, ball) < 0), so holding the ball forever is not optimal.
    true_theta=(0.07, -0.04, 0.06, -0.03, 0.41, -0.12, 0.86),
    goal="hoop",
    instructions="Placing: The goal is to teach the robot to put the basketball inside the hoop.",
    authors_reward_scale=100.0,
    sweep_reward_scale=25.0,
    paper_rate=8.4,
)


def _real(twin: TaskProfile, entry: TaskEntry, **own: object) -> TaskProfile:
    """A real task's row: its twin's, without the authors' simulated figures, with ``own``."""
    return dataclasses.replace(
        twin,
        entry=entry,
        authors_reward_scale=None,
        paper_rate=None,
        exact_teacher=False,
        **own,
    )


REACHING_REAL_PROFILE = _real(
    REACHING_SIM_PROFILE,
    catalog.REACHING_REAL,
    train_steps=1250,
    study_queries=30,
    queries_per_dimension=6,
    instructions="Reaching: The goal is to teach the robot arm in front of the camera to "
    "move its hand to the designated region on its table.",
)
PLACING_REAL_PROFILE = _real(
    PLACING_SIM_PROFILE,
    catalog.PLACING_REAL,
    train_steps=2500,
    study_queries=30,
    instructions="Placing: The goal is to teach the robot arm in front of the camera to put "
    "the ball inside the hoop.",
)

#: Every task's profile, by name: the simulated ones in the appendix's order, then the real.
PROFILES: dict[str, TaskProfile] = {
    p.name: p
    for p in (
        LUNAR_LANDER_PROFILE,
        REACHING_SIM_PROFILE,
        PLACING_SIM_PROFILE,
        REACHING_REAL_PROFILE,
        PLACING_REAL_PROFILE,
    )
}
#: ... the simulated ones alone (what ``sim.make`` builds without an arm).
SIM_PROFILES: dict[str, TaskProfile] = {n: p for n, p in PROFILES.items() if not p.entry.real}


def profile(name: str) -> TaskProfile:
    """The profile of a task, or ``sim.catalog.UnknownTask`` naming the known ones."""
    entry = catalog.task(name)
    return PROFILES[entry.name]


assert set(PROFILES) == set(catalog.ALL_TASKS), (
    "sim.catalog and learners.profiles list different tasks"
)

__all__ = ["PROFILES", "SIM_PROFILES", "TaskProfile", "profile"]

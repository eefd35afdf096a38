"""Configuration of the preference learners: Table 5's hyperparameters as named presets."""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from learners import catalog, profiles
from learners.profiles import TaskProfile

TASKS = catalog.TASK_NAMES
METHODS = catalog.PREFERENCE_ALGOS
DIMENSION_ORDERS = ("index", "variance", "rarest")
DRPL_CANDIDATES = ("differ", "isolate")


def default_cache_dir() -> Path:
    """Where collected trajectory pools are cached (``DUALGUIDE_CACHE`` overrides it)."""
    root = os.environ.get("DUALGUIDE_CACHE") or Path.home() / ".cache" / "dualguide"
    return Path(root) / "preference_pools"


@dataclass(frozen=True)
class PreferenceConfig:
    """Hyperparameters of one preference-learning run.

    queries: the query budget (Table 5: 60 Lunar-Lander, 60 Reaching-Sim, 70 Placing-Sim).
    queries_per_dimension: DRPL's queries on one feature dimension before the next (Table 5: 10).
    pool_size: collected full trajectories the queries are drawn from (Table 5: 120).
    pool_horizon: steps per pooled trajectory at most (the appendix gives no horizon).
    pool_seed: seed of the pool collection, separate from the learner's seed so that
        several learner seeds share one cached pool.
    fragment_length: steps of a ``random_fragment`` fragment (and DRPL's candidates).
    segment_min_length / segment_max_length: DRPL-SS scene-graph segments shorter than the
        minimum are merged with the next one (a clip of one frame cannot be judged), longer
        ones are split.
    candidate_pairs: candidate pairs DRPL scores by expected information gain per query.
    beta: rationality of the softmax (Bradley-Terry) user model of the belief. APReL's
        default is 1 on normalised features; Phi here counts steps, and beta = 3 fits the
        near-deterministic oracle better (RESULTS.md, preference section: the sweep over
        beta in {1, 3, 10}).
    num_samples, burnin, thin, proposal_sigma: the Metropolis-Hastings sampler of the
        belief (APReL's defaults: 100, 200, 20, 0.05).
    dimension_order: DRPL's order over feature dimensions: "index" (0, 1, 2, ... as in
        the paper's "dimension by dimension"), "variance" (the dimension with the largest
        posterior variance among those not yet visited in the current cycle) or "rarest"
        (the first block on the dimension whose feature holds on the fewest pool steps,
        then the others in index order).
    drpl_candidates: which pairs DRPL scores for dimension d: "differ" (Phi differ along
        d) or "isolate" (Phi differ along d only, topped up with pairs where d is the
        largest difference; RESULTS.md compares them).
    cache_dir: where pools are cached; None uses :func:`default_cache_dir`.
    """

    queries: int = 60
    queries_per_dimension: int = 10
    pool_size: int = 120
    pool_horizon: int = 200
    pool_seed: int = 0
    fragment_length: int = 10
    segment_min_length: int = 3
    segment_max_length: int = 40
    candidate_pairs: int = 2000
    beta: float = 3.0
    num_samples: int = 100
    burnin: int = 200
    thin: int = 20
    proposal_sigma: float = 0.05
    dimension_order: str = "index"
    drpl_candidates: str = "differ"
    cache_dir: str | None = None

    def __post_init__(self) -> None:
        if self.queries < 0:
            raise ValueError(f"queries must be >= 0, got {self.queries}")
        if self.queries_per_dimension < 1:
            raise ValueError("queries_per_dimension must be >= 1")
        if self.dimension_order not in DIMENSION_ORDERS:
            raise ValueError(
                f"dimension_order must be one of {DIMENSION_ORDERS}, got {self.dimension_order!r}"
            )
        if self.drpl_candidates not in DRPL_CANDIDATES:
            raise ValueError(
                f"drpl_candidates must be one of {DRPL_CANDIDATES}, got {self.drpl_candidates!r}"
            )
        if self.fragment_length < 1 or self.segment_min_length < 1:
            raise ValueError("fragment_length and segment_min_length must be >= 1")

    def with_(self, **changes: Any) -> PreferenceConfig:
        """A copy with some fields changed (``PRESETS[task].with_(queries=10)``)."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (for a learner's saved state)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PreferenceConfig:
        """Inverse of :meth:`to_dict`."""
        return cls(**data)

    def resolved_cache_dir(self) -> Path:
        """The pool cache folder this config points at."""
        return Path(self.cache_dir) if self.cache_dir else default_cache_dir()


# Table 5, from each task's profile (learners.profiles). Horizons and fragment lengths are
# this project's choices (the appendix is silent): Reaching/Placing decide at 5 Hz, so 50
# steps = 10 s of robot time per episode. Study conditions default to the same budgets,
# queries per dimension and fragment lengths (learners.catalog).
def _table5(task: TaskProfile) -> PreferenceConfig:
    return PreferenceConfig(
        queries=task.study_queries,
        queries_per_dimension=task.queries_per_dimension,
        pool_horizon=task.pool_horizon,
        fragment_length=task.fragment_length,
        segment_min_length=task.segments[0],
        segment_max_length=task.segments[1],
    )


PRESETS: dict[str, PreferenceConfig] = {p.name: _table5(p) for p in profiles.SIM_PROFILES.values()}
LUNAR_LANDER = PRESETS[profiles.LUNAR_LANDER_PROFILE.name]
REACHING_SIM = PRESETS[profiles.REACHING_SIM_PROFILE.name]
PLACING_SIM = PRESETS[profiles.PLACING_SIM_PROFILE.name]


def preset(task: str) -> PreferenceConfig:
    """The Table 5 preset of a task, with a clear error for an unknown name.

    A real task (Reaching-Real, Placing-Real) takes its simulated twin's preset with its
    own query budget (Table 5: 30); its pool is the one collected on the robot
    (:mod:`learners.preference.robot_pool`).
    """
    if task in PRESETS:
        return PRESETS[task]
    if task in catalog.REAL_TASK_NAMES:
        return PRESETS[catalog.twin(task)].with_(queries=profiles.profile(task).study_queries)
    raise ValueError(f"unknown task {task!r}; choose one of {', '.join(TASKS)}")

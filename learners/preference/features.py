"""Reward features phi(s, a) from the scene graph, Phi(xi) (appendix Eq. 2) and the true theta.

The appendix assumes r(s, a) = theta^T phi(s, a) with features that "naturally overlap with
abstract state dimensions in the scene graphs", and says the oracle uses "selected
features". Table 5's budgets are 10 queries per dimension times the number of features
(Lunar-Lander 60, Reaching-Sim 60, Placing-Sim 70); this project reads that as 6, 6 and 7
selected features and picks them as follows (a choice, documented here and in RESULTS.md;
each task's profile, :mod:`learners.profiles`, lists its features and true weights):

- lunar-lander: six of Table 1's twelve predicates, the ones a safe landing is about.
- reaching-sim: Table 2's four line predicates, plus two derived predicates named like
  the scene graph: ``inside(gripper, targetArea)`` (the task's +1 region: right of the red
  line, left of the green line and between the blue and black lines) and
  ``moving(gripper)`` (the commanded displacement is more than half its range: effort).
- placing-sim: Table 3's six predicates plus ``release(ball, hoop)``: the gripper opens
  while it holds the ball above the hoop (the event that earns the task's +1).

Each feature is a {0, 1} predicate of (s, a), so Phi of a fragment counts the steps where
it holds. The true theta of each task (unit norm, :data:`TRUE_THETA`) is what the
synthetic oracle prefers; its signs follow the task's reward and its magnitudes are a
documented choice. The magnitudes are deliberately not commensurate (not 0.2 and 0.2):
Phi counts steps, so round weights make exact ties theta^T Phi(a) = theta^T Phi(b) common,
and the oracle answers a tie with 1 ("otherwise"), which is misleading evidence.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from learners.preference.numerics import norm
from learners.profiles import SIM_PROFILES, TaskProfile
from sim.catalog import UnknownTask, twin


def sim_twin(task: str) -> str:
    """A real task's simulated twin (``sim.catalog.twin``); a name not in the catalog as given."""
    try:
        return twin(task)
    except UnknownTask:  # the caller's own lookup says what is known
        return task


# A derived predicate: (abstract_states [T, G] bool, states [T, ds], actions [T, da],
# scene-graph names) -> [T] bool.
Derived = Callable[[np.ndarray, np.ndarray, np.ndarray, Sequence[str]], np.ndarray]


class FeatureError(ValueError):
    """The task's scene graph lacks a predicate that its features need."""


def _sg(names: Sequence[str], abstract_states: np.ndarray, name: str) -> np.ndarray:
    try:
        return abstract_states[:, list(names).index(name)].astype(bool)
    except ValueError:
        raise FeatureError(
            f"scene graph has no predicate {name!r}; it has: {', '.join(names)}"
        ) from None


def inside_target_area(g: np.ndarray, s: np.ndarray, a: np.ndarray, names: Sequence[str]):
    """``inside(gripper, targetArea)``: between the four lines of Table 2."""
    return (
        ~_sg(names, g, "left(gripper, redLine)")
        & _sg(names, g, "left(gripper, greenLine)")
        & ~_sg(names, g, "inFront(gripper, blueLine)")
        & _sg(names, g, "inFront(gripper, blackLine)")
    )


def moving_gripper(g: np.ndarray, s: np.ndarray, a: np.ndarray, names: Sequence[str]):
    """``moving(gripper)``: the commanded xy displacement exceeds half its normalised range."""
    return np.linalg.norm(np.asarray(a, dtype=float)[:, :2], axis=1) > 0.5


def release_above_hoop(g: np.ndarray, s: np.ndarray, a: np.ndarray, names: Sequence[str]):
    """``release(ball, hoop)``: the gripper opens (action < 0) holding the ball above the hoop."""
    opens = np.asarray(a, dtype=float)[:, 3] < 0.0
    return _sg(names, g, "above(gripper, hoop)") & _sg(names, g, "inside(gripper, ball)") & opens


@dataclass(frozen=True)
class FeatureSpec:
    """The reward features of one task: names, and how each is computed.

    names: feature names, each a scene-graph predicate or a key of ``derived``.
    derived: derived predicates by name.
    """

    names: tuple[str, ...]
    derived: dict[str, Derived] = field(default_factory=dict)

    @property
    def dim(self) -> int:
        """Number of features."""
        return len(self.names)

    def phi(
        self,
        abstract_states: np.ndarray,
        states: np.ndarray,
        actions: np.ndarray,
        scene_graph_names: Sequence[str],
    ) -> np.ndarray:
        """phi(s_t, a_t) for every step: a [T, dim] float array of {0, 1}."""
        g = np.atleast_2d(np.asarray(abstract_states, dtype=bool))
        s = np.atleast_2d(np.asarray(states, dtype=float))
        a = np.atleast_2d(np.asarray(actions, dtype=float))
        cols = []
        for name in self.names:
            if name in self.derived:
                cols.append(self.derived[name](g, s, a, scene_graph_names))
            else:
                cols.append(_sg(scene_graph_names, g, name))
        return np.stack(cols, axis=1).astype(np.float64)


#: The derived predicates by name (a task's profile lists them after its scene-graph ones).
DERIVED: dict[str, Derived] = {
    "inside(gripper, targetArea)": inside_target_area,
    "moving(gripper)": moving_gripper,
    "release(ball, hoop)": release_above_hoop,
}


def _spec(task: TaskProfile) -> FeatureSpec:
    """A task's features: its profile's names, scene-graph ones read by their column."""
    unknown = [
        n for n in task.features if n not in DERIVED and n not in task.entry.scene_graph_names
    ]
    if unknown:
        raise FeatureError(f"{task.name}: no scene-graph column or derivation for {unknown}")
    return FeatureSpec(
        names=task.features, derived={n: DERIVED[n] for n in task.features if n in DERIVED}
    )


def _unit(v: Sequence[float]) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / norm(v)


#: Each simulated task's features (its profile's ``features``, learners.profiles).
FEATURES: dict[str, FeatureSpec] = {p.name: _spec(p) for p in SIM_PROFILES.values()}
#: The oracle's weights (each profile's ``true_theta``), in the order of
#: ``FEATURES[task].names``, normalised to unit length.
TRUE_THETA: dict[str, np.ndarray] = {p.name: _unit(p.true_theta) for p in SIM_PROFILES.values()}


def feature_spec(task: str) -> FeatureSpec:
    """The features of a task, with a clear error for an unknown task."""
    try:
        return FEATURES[sim_twin(task)]
    except KeyError:
        raise ValueError(
            f"no features defined for task {task!r}; known: {', '.join(FEATURES)}"
        ) from None


def trajectory_features(phi: np.ndarray) -> np.ndarray:
    """Phi(xi) = sum of phi(s, a) over the steps of a trajectory or fragment (Eq. 2)."""
    return np.asarray(phi, dtype=float).sum(axis=0)


def reward(theta: np.ndarray, features: np.ndarray) -> np.ndarray:
    """r(xi) = theta^T Phi(xi) (Eq. 2); works on one Phi or a stack of them."""
    return np.asarray(features, dtype=float) @ np.asarray(theta, dtype=float)

"""Query strategies: which two fragments of the pool to show next. Each is a small class.

- ``random_fragment``: two random fixed-length fragments (a random trajectory, a random
  start), as in the preference-learning baselines.
- ``full_trajectory``: two distinct random full trajectories.
- ``drpl``: dimension by dimension (appendix section 3, Algorithm 2 line 4): for each
  feature dimension d in turn, ``queries_per_dimension`` queries (Table 5: 10), each
  chosen by expected information gain under the current belief among candidate pairs of
  fixed-length fragments whose Phi differ along d.
- ``drpl-ss``: DRPL over *scene-graph segments*, fragments cut where the abstract state
  changes (:meth:`TrajectoryPool.scene_graph_segments`). The appendix names DRPL-SS without
  defining it; this definition is the project's (DESIGN.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from learners.preference.acquisition_functions import mutual_information
from learners.preference.belief_models import SamplingBasedBelief
from learners.preference.config import PreferenceConfig
from learners.preference.data_types import FragmentKey
from learners.preference.trajectory import FragmentSet, TrajectoryPool


class QueryStrategy(Protocol):
    """Chooses the k-th query (0-based) given the current belief."""

    name: str

    def select(
        self, k: int, belief: SamplingBasedBelief, rng: np.random.Generator
    ) -> tuple[FragmentKey, FragmentKey]: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...


class _Stateless:
    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        pass


class RandomFragment(_Stateless):
    """Random pairs of random fixed-length fragments."""

    name = "random_fragment"

    def __init__(self, pool: TrajectoryPool, length: int) -> None:
        self.pool, self.length = pool, length

    def _fragment(self, rng: np.random.Generator) -> FragmentKey:
        i = int(rng.integers(len(self.pool)))
        n = len(self.pool.trajectories[i])
        if n <= self.length:
            return i, 0, n
        s = int(rng.integers(n - self.length + 1))
        return i, s, s + self.length

    def select(self, k, belief, rng):
        a = self._fragment(rng)
        b = self._fragment(rng)
        while b == a and len(self.pool) > 1:
            b = self._fragment(rng)
        return a, b


class FullTrajectory(_Stateless):
    """Random pairs of distinct full trajectories."""

    name = "full_trajectory"

    def __init__(self, pool: TrajectoryPool) -> None:
        self.pool = pool

    def select(self, k, belief, rng):
        i, j = rng.choice(len(self.pool), size=2, replace=len(self.pool) < 2)
        return (
            (int(i), 0, len(self.pool.trajectories[i])),
            (int(j), 0, len(self.pool.trajectories[j])),
        )


class DRPL:
    """Dimension-by-dimension queries chosen by expected information gain.

    pool: the trajectory pool.
    fragments: the fragments candidates are drawn from.
    config: queries_per_dimension, candidate_pairs and dimension_order are used.
    """

    name = "drpl"

    def __init__(
        self, pool: TrajectoryPool, fragments: FragmentSet, config: PreferenceConfig
    ) -> None:
        self.pool, self.fragments, self.config = pool, fragments, config
        self.dims_used: list[int] = []
        # Dimensions along which some two fragments differ: others cannot be queried.
        spread = fragments.features.max(axis=0) - fragments.features.min(axis=0)
        self.queryable = [d for d in range(pool.dim) if spread[d] > 0]
        phi = np.concatenate([t.phi for t in pool.trajectories]) if len(pool) else np.zeros((0, 1))
        # Steps of the pool on which each feature holds: the "rarest" order starts with
        # the fewest (Reaching's inside(gripper, targetArea), Placing's release(ball, hoop)).
        self.support = (phi != 0).sum(axis=0) if len(phi) else np.zeros(pool.dim, dtype=int)

    def dimension(self, k: int, belief: SamplingBasedBelief) -> int:
        """The feature dimension the k-th query is about."""
        per, dims = self.config.queries_per_dimension, self.queryable or list(range(self.pool.dim))
        if k % per != 0 and self.dims_used:
            return self.dims_used[-1]
        block = k // per
        if self.config.dimension_order == "index":
            return dims[block % len(dims)]
        if self.config.dimension_order == "rarest":
            rarest = min(dims, key=lambda d: (self.support[d], d))
            return [rarest, *(d for d in dims if d != rarest)][block % len(dims)]
        cycle = block % len(dims)
        blocks = self.dims_used[::per]
        visited = set(blocks[len(blocks) - cycle :]) if cycle else set()
        var = belief.samples.var(axis=0)
        return max((d for d in dims if d not in visited), key=lambda d: var[d])

    def candidates(self, d: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Candidate pairs (index arrays into ``fragments``) whose Phi differ along d.

        With ``drpl_candidates="isolate"`` only the strictest kind among the same random
        draws is kept: the pairs that differ along d only if there are any, else those
        where d is the largest difference, else any that differ along d.
        """
        n, want = len(self.fragments), self.config.candidate_pairs
        feats = self.fragments.features[:, d]
        found_i, found_j = [], []
        for _ in range(20):
            i, j = rng.integers(n, size=(2, 4 * want))
            ok = feats[i] != feats[j]
            found_i.append(i[ok])
            found_j.append(j[ok])
            if sum(map(len, found_i)) >= want:
                break
        i, j = np.concatenate(found_i), np.concatenate(found_j)
        if self.config.drpl_candidates == "isolate" and len(i):
            diff = np.abs(self.fragments.features[i] - self.fragments.features[j])
            others = np.delete(diff, d, axis=1)
            top = others.max(axis=1) if others.shape[1] else np.zeros(len(i))
            tier = np.where(top == 0, 0, np.where(diff[:, d] >= top, 1, 2))
            keep = tier == tier.min()
            i, j = i[keep], j[keep]
        return i[:want], j[:want]

    def select(self, k, belief, rng):
        d = self.dimension(k, belief)
        self.dims_used.append(d)
        i, j = self.candidates(d, rng)
        if len(i) == 0:  # no two fragments differ along any queryable dimension
            i, j = rng.integers(len(self.fragments), size=(2, 1))
        diffs = self.fragments.features[i] - self.fragments.features[j]
        gain = mutual_information(diffs, belief.samples, belief.user_model)
        # Rounded before the argmax: gains equal in exact arithmetic (a pair and its mirror
        # image) differ in the last bits of exp/log2, which NumPy computes with other SIMD
        # code on another CPU; the first of the tied pairs then wins on every machine.
        best = int(np.argmax(np.round(gain, 12)))
        return self.fragments.key(int(i[best])), self.fragments.key(int(j[best]))

    def state_dict(self) -> dict[str, Any]:
        return {"dims_used": list(self.dims_used)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.dims_used = [int(d) for d in state.get("dims_used", [])]


class DRPLSS(DRPL):
    """DRPL over scene-graph segments (fragments cut where the abstract state changes)."""

    name = "drpl-ss"


@dataclass(frozen=True)
class Method:
    """A query method: the fragments its queries compare, and its strategy over them.

    prepared: whether its candidate clips are a fixed set of about a thousand that a server
    draws ahead of its studies (``app.workers.prepare_clips``); False where its queries
    may show any window (drawn ahead only where the pool has few).
    """

    fragments: Callable[[TrajectoryPool, PreferenceConfig], FragmentSet]
    # (pool, its fragments when asked for, config): only DRPL's list them all
    strategy: Callable[[TrajectoryPool, Callable[[], FragmentSet], PreferenceConfig], QueryStrategy]
    prepared: bool = True


#: every query method by name; a new one is one entry here (and one in ``learners.catalog``)
METHODS: dict[str, Method] = {
    # DRPL's windows, half a fragment apart
    "drpl": Method(
        lambda pool, c: pool.windows(c.fragment_length, max(1, c.fragment_length // 2)),
        lambda pool, fragments, c: DRPL(pool, fragments(), c),
    ),
    # DRPL-SS's scene-graph segments
    "drpl-ss": Method(
        lambda pool, c: pool.scene_graph_segments(c.segment_min_length, c.segment_max_length),
        lambda pool, fragments, c: DRPLSS(pool, fragments(), c),
    ),
    # every window of the fragment length, two drawn at random per query
    "random_fragment": Method(
        lambda pool, c: pool.windows(c.fragment_length),
        lambda pool, fragments, c: RandomFragment(pool, c.fragment_length),
        # every window: drawn ahead only where a pool has few (Reaching-Sim's 2,509, not
        # Lunar-Lander's 16,765: app.workers.prepare_clips.MOST_ANY_WINDOW)
        prepared=False,
    ),
    # the whole trajectories
    "full_trajectory": Method(
        lambda pool, c: pool.full_trajectories(),
        lambda pool, fragments, c: FullTrajectory(pool),
    ),
}


#: The methods whose candidate clips a server draws ahead (``Method.prepared``).
PREPARED_METHODS: tuple[str, ...] = tuple(name for name, m in METHODS.items() if m.prepared)


def _method(name: str) -> Method:
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; choose {', '.join(METHODS)}") from None


def make_strategy(method: str, pool: TrajectoryPool, config: PreferenceConfig) -> QueryStrategy:
    """The query strategy named ``method`` (a key of :data:`METHODS`)."""
    m = _method(method)
    return m.strategy(pool, lambda: m.fragments(pool, config), config)


def query_fragments(method: str, pool: TrajectoryPool, config: PreferenceConfig) -> FragmentSet:
    """The fragments the queries of ``method`` compare (:data:`METHODS`)."""
    return _method(method).fragments(pool, config)

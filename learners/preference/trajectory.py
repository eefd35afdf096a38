"""Trajectories, fragments of them, and the pool the preference queries are drawn from.

Named after APReL's ``basics/trajectory.py``: a :class:`Trajectory` holds one collected
episode with what is needed to compute Phi of any fragment and to render it later (the
environment snapshots of its steps); a :class:`FragmentSet` is a set of fragments with
their features matrix, which the query strategies score in one NumPy operation.
"""

from __future__ import annotations

import pickle
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from learners.teacher import Segment


@dataclass
class Trajectory:
    """One collected episode, step t being (s_t, a_t).

    states, actions: [T, ds] and [T, da].
    abstract_states: [T, G] scene graph of each step (booleans).
    phi: [T, d] reward features of each step.
    snapshots: T environment snapshots, snapshot t taken before a_t (for rendering).
    env_rewards: [T] the task's own reward (for reference, not used by the learners).
    success: whether the episode reported ``info["is_success"]``.
    policy: name of the collection policy.
    """

    states: np.ndarray
    actions: np.ndarray
    abstract_states: np.ndarray
    phi: np.ndarray
    snapshots: list[Any]
    env_rewards: np.ndarray
    success: bool = False
    policy: str = ""

    def __len__(self) -> int:
        return len(self.actions)


@dataclass
class FragmentSet:
    """Fragments (trajectory index, start, end) of a pool with their Phi, one row each."""

    traj: np.ndarray
    start: np.ndarray
    end: np.ndarray
    features: np.ndarray

    def __len__(self) -> int:
        return len(self.traj)

    def key(self, i: int) -> tuple[int, int, int]:
        """The (trajectory, start, end) of fragment i, as stored in a learner's answers."""
        return int(self.traj[i]), int(self.start[i]), int(self.end[i])


@dataclass
class TrajectoryPool:
    """The collected full trajectories of one task (Table 5: 120 of them).

    task: the task name.
    trajectories: the episodes.
    feature_names: names of the phi columns.
    scene_graph_names: names of the abstract-state columns.
    meta: how the pool was collected (policy mix, seed, horizon).
    """

    task: str
    trajectories: list[Trajectory]
    feature_names: list[str]
    scene_graph_names: list[str]
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._cum = [
            np.vstack([np.zeros((1, t.phi.shape[1])), np.cumsum(t.phi, axis=0)])
            for t in self.trajectories
        ]

    def __len__(self) -> int:
        return len(self.trajectories)

    @property
    def dim(self) -> int:
        """Number of reward features."""
        return len(self.feature_names)

    def snapshots(self) -> Iterator[Any]:
        """Every recorded moment of the pool, one trajectory after another (for clips)."""
        for trajectory in self.trajectories:
            yield from trajectory.snapshots or []

    def features(self, traj: int, start: int, end: int) -> np.ndarray:
        """Phi of steps [start, end) of trajectory ``traj`` (Eq. 2)."""
        cum = self._cum[traj]
        return cum[end] - cum[start]

    def _set(self, keys: Sequence[tuple[int, int, int]]) -> FragmentSet:
        arr = np.asarray(keys, dtype=np.int64).reshape(-1, 3)
        feats = np.array([self.features(*k) for k in arr]).reshape(len(arr), self.dim)
        return FragmentSet(arr[:, 0], arr[:, 1], arr[:, 2], feats)

    def full_trajectories(self) -> FragmentSet:
        """Every trajectory as one fragment."""
        return self._set([(i, 0, len(t)) for i, t in enumerate(self.trajectories)])

    def windows(self, length: int, stride: int = 1) -> FragmentSet:
        """Every fixed-length fragment (shorter trajectories give one whole fragment)."""
        keys = []
        for i, t in enumerate(self.trajectories):
            n = len(t)
            if n <= length:
                keys.append((i, 0, n))
                continue
            starts = list(range(0, n - length + 1, stride))
            if starts[-1] != n - length:  # always include the window ending at the last step
                starts.append(n - length)
            keys.extend((i, s, s + length) for s in starts)
        return self._set(keys)

    def scene_graph_segments(self, min_length: int, max_length: int) -> FragmentSet:
        """Fragments cut where the abstract state changes (DRPL-SS's segments).

        A run of steps with one abstract state is one segment; runs shorter than
        ``min_length`` are merged into the next run, and a short last run into the one
        before it (so a clip shows at least that many steps, unless the whole trajectory is
        shorter); runs longer than ``max_length`` are split into the fewest pieces of at
        most it, of nearly equal length (so no piece is a short remainder).
        """
        keys = []
        for i, t in enumerate(self.trajectories):
            g = np.asarray(t.abstract_states, dtype=bool)
            change = np.flatnonzero(np.any(g[1:] != g[:-1], axis=1)) + 1
            runs: list[list[int]] = []
            start = 0
            for end in [*change.tolist(), len(t)]:
                if end - start < min_length and end != len(t):
                    continue
                runs.append([start, end])
                start = end
            if len(runs) > 1 and runs[-1][1] - runs[-1][0] < min_length:
                last = runs.pop()
                runs[-1][1] = last[1]
            for start, end in runs:
                pieces = -(-(end - start) // max_length)
                cuts = np.linspace(start, end, pieces + 1).round().astype(int)
                keys += [(i, int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
        return self._set(keys)

    def segment(self, traj: int, start: int, end: int, **meta: Any) -> Segment:
        """The teacher's view of a fragment: arrays, Phi, abstract states and snapshots."""
        t = self.trajectories[traj]
        return Segment(
            states=t.states[start:end],
            actions=t.actions[start:end],
            features=self.features(traj, start, end),
            abstract_states=t.abstract_states[start:end],
            snapshots=list(t.snapshots[start:end]) if t.snapshots else None,
            meta={"task": self.task, "trajectory": traj, "start": start, "end": end, **meta},
        )

    def save(self, path: Path) -> None:
        """Pickle the pool (atomically, so a crash leaves no half-written cache)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        with open(tmp, "wb") as f:
            pickle.dump(
                {
                    "task": self.task,
                    "trajectories": self.trajectories,
                    "feature_names": self.feature_names,
                    "scene_graph_names": self.scene_graph_names,
                    "meta": self.meta,
                },
                f,
                protocol=pickle.HIGHEST_PROTOCOL,
            )
        tmp.replace(path)

    @classmethod
    def load(cls, path: Path) -> TrajectoryPool:
        """Inverse of :meth:`save`."""
        with open(path, "rb") as f:
            return cls(**pickle.load(f))

"""A trial's environment steps on disk, and the episodes a dataset export is made of.

An evaluative trial's worker records every step its learner takes (``FeedbackEnv``'s
``on_transition``): the observation before and after, the action, the task's reward,
terminated / truncated, whether the participant was asked and what they answered, and the
step's abstract state. :class:`TransitionLog` keeps them in memory (a tuple a step) and
appends what it holds to one file of fixed-size records (``steps.bin``, its record layout
in ``layout.npy``) when it is flushed, which the trial does right before each checkpoint:
a killed worker loses only steps its restart takes again from that checkpoint. A
restarted worker cuts a record the kill left half-written and appends after the rest;
where a step is recorded twice the later record counts (the replayed step, or every step
of a trial replayed from its seed).

:class:`DatasetEpisode` is one episode as the dataset export (``app.services.datasets``)
writes it, in Minari's layout: ``observations`` has one row more than ``actions`` (the
reset's), and so has each array of ``infos`` (row i belongs to observation i: row 0 to
the reset, row t + 1 to what step t returned).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: the folder of a trial's log, inside its checkpoint folder
FOLDER = "transitions"
RECORDS = "steps.bin"
LAYOUT = "layout.npy"
SPACES = "spaces.npz"
#: the fields of a record, in order (the observations and actions keep the env's dtype)
FIELDS = (
    "step",
    "episode",
    "episode_step",
    "observation",
    "action",
    "reward",
    "next_observation",
    "terminated",
    "truncated",
    "queried",
    "answer",
    "abstract_state",
)
_SCALARS = {
    "step": np.int64,
    "episode": np.int64,
    "episode_step": np.int64,
    "reward": np.float64,
    "terminated": np.bool_,
    "truncated": np.bool_,
    "queried": np.bool_,
    "answer": np.int8,
}


class TransitionLog:
    """The steps of one trial, appended as they are taken and flushed to its file.

    folder: where the log goes (created); observation_space, action_space: the env's
    spaces (Boxes), written once beside it so an export needs no env.
    """

    def __init__(self, folder: Path, observation_space: Any, action_space: Any) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self._rows: list[tuple[Any, ...]] = []
        self._layout = read_layout(self.folder)
        if self._layout is not None:
            _cut_partial(self.folder / RECORDS, self._layout.itemsize)
        spaces = self.folder / SPACES
        if not spaces.exists():
            tmp = spaces.with_name(spaces.name + ".tmp")
            with open(tmp, "wb") as fh:
                np.savez(
                    fh,
                    observation_low=np.asarray(observation_space.low),
                    observation_high=np.asarray(observation_space.high),
                    action_low=np.asarray(action_space.low),
                    action_high=np.asarray(action_space.high),
                )
            os.replace(tmp, spaces)

    def append(
        self,
        step: int,
        episode: int,
        episode_step: int,
        observation: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_observation: np.ndarray,
        terminated: bool,
        truncated: bool,
        queried: bool,
        answer: int,
        abstract_state: np.ndarray,
    ) -> None:
        """Keep one step (copies of its arrays) until the next :meth:`flush`."""
        self._rows.append(
            (
                step,
                episode,
                episode_step,
                np.array(observation),
                np.array(action),
                reward,
                np.array(next_observation),
                terminated,
                truncated,
                queried,
                answer,
                np.array(abstract_state, dtype=bool),
            )
        )

    def flush(self) -> None:
        """Append the steps kept since the last flush to the log file."""
        if not self._rows:
            return
        if self._layout is None:
            self._layout = _layout_of(self._rows[0])
            tmp = self.folder / (LAYOUT + ".tmp")
            with open(tmp, "wb") as fh:
                np.save(fh, np.zeros(0, self._layout))
            os.replace(tmp, self.folder / LAYOUT)
        records = np.array(self._rows, dtype=self._layout)
        with open(self.folder / RECORDS, "ab") as fh:
            fh.write(records.tobytes())
        self._rows = []


def _layout_of(row: tuple[Any, ...]) -> np.dtype:
    """The record layout of a trial's steps, from its first step."""
    parts = []
    for name, value in zip(FIELDS, row, strict=True):
        if name in _SCALARS:
            parts.append((name, _SCALARS[name]))
        else:
            parts.append((name, value.dtype, value.shape))
    return np.dtype(parts)


def read_layout(folder: Path) -> np.dtype | None:
    """The record layout of the log in ``folder`` (None before its first flush)."""
    path = Path(folder) / LAYOUT
    return np.load(path).dtype if path.exists() else None


def _cut_partial(path: Path, itemsize: int) -> None:
    """Drop a record a killed writer left half-written at the end of the log."""
    if path.exists() and path.stat().st_size % itemsize:
        os.truncate(path, path.stat().st_size // itemsize * itemsize)


def read_steps(folder: Path) -> dict[str, np.ndarray]:
    """Every recorded step of a trial's log, in step order, one row per step.

    A step recorded again (after a restart) keeps its last record; a half-written record
    at the end is left out. Empty when nothing was logged.
    """
    folder = Path(folder)
    layout = read_layout(folder)
    if layout is None or not (folder / RECORDS).exists():
        return {}
    count = (folder / RECORDS).stat().st_size // layout.itemsize
    records = np.fromfile(folder / RECORDS, dtype=layout, count=count)
    steps = records["step"]
    # the last record of each step: np.unique on the reversed steps finds it first
    _, last_reversed = np.unique(steps[::-1], return_index=True)
    keep = len(steps) - 1 - last_reversed  # (in step order, as np.unique sorts)
    return {name: records[name][keep] for name in FIELDS}


def read_spaces(folder: Path) -> tuple[Any, Any] | None:
    """The observation and action spaces a trial's log was recorded in (gymnasium Boxes)."""
    path = Path(folder) / SPACES
    if not path.exists():
        return None
    from gymnasium.spaces import Box

    with np.load(path) as data:
        obs = Box(data["observation_low"], data["observation_high"])
        act = Box(data["action_low"], data["action_high"])
    return obs, act


@dataclass
class DatasetEpisode:
    """One episode of a dataset export (Minari's layout; see the module doc).

    observations: [T + 1, ds]; actions: [T, da]; rewards, terminations, truncations: [T].
    infos: per-step arrays, each with T + 1 rows (row 0: the reset).
    metadata: flat facts about the episode (study, participant, trial, condition...).
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    infos: dict[str, np.ndarray] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.actions)


def episodes_of_steps(steps: dict[str, np.ndarray]) -> list[DatasetEpisode]:
    """A trial's recorded steps (:func:`read_steps`) as its learner's episodes.

    An episode begins at a step whose ``episode_step`` is 1 (the first after a reset). The
    last episode of a trial usually ends because the budget was spent, not the task: its
    last step is marked truncated (a limit from outside the task, as gymnasium's time
    limits are), and so is an episode a restart could not resume. Infos: ``step`` (the
    learner's global step), ``queried`` (a person answered at this step), ``answer`` (+1 /
    -1 / 0; 0 where not asked), ``abstract_state`` (the scene graph of the step).
    """
    if not steps or len(steps["step"]) == 0:
        return []
    starts = np.flatnonzero(steps["episode_step"] == 1)
    if len(starts) == 0 or starts[0] != 0:
        starts = np.concatenate([[0], starts])
    bounds = [*starts.tolist(), len(steps["step"])]
    episodes = []
    for start, end in zip(bounds[:-1], bounds[1:], strict=True):
        part = {name: values[start:end] for name, values in steps.items()}
        terminations = part["terminated"].copy()
        truncations = part["truncated"].copy()
        if not (terminations[-1] or truncations[-1]):
            truncations[-1] = True
        abstract = part["abstract_state"]
        episodes.append(
            DatasetEpisode(
                observations=np.concatenate([part["observation"][:1], part["next_observation"]]),
                actions=part["action"],
                rewards=part["reward"],
                terminations=terminations,
                truncations=truncations,
                infos={
                    "step": np.concatenate([part["step"][:1] - 1, part["step"]]),
                    "queried": np.concatenate([[False], part["queried"]]),
                    "answer": np.concatenate([np.zeros(1, np.int8), part["answer"]]),
                    "abstract_state": np.concatenate([np.zeros_like(abstract[:1]), abstract]),
                },
                metadata={"learner_episode": int(part["episode"][0])},
            )
        )
    return episodes


@dataclass
class RecordedEpisodes:
    """Episodes with the spaces their observations and actions live in (gymnasium Boxes)."""

    episodes: list[DatasetEpisode]
    observation_space: Any
    action_space: Any


def recorded_episodes(checkpoint_dir: Path) -> RecordedEpisodes | None:
    """The episodes a trial's log in ``checkpoint_dir`` holds (None: it has no log)."""
    folder = Path(checkpoint_dir) / FOLDER
    spaces = read_spaces(folder)
    if spaces is None:
        return None
    return RecordedEpisodes(episodes_of_steps(read_steps(folder)), *spaces)

"""Dataset exports: a study's steps with its participants' answers, for offline RL and
offline reward learning, as a Minari dataset or as Parquet files.

What a study holds depends on its guidance type (``app.guidance``):

- evaluative: the steps every trial's learner took (its worker logs them,
  :mod:`app.contracts.transitions`), one episode per learner episode, with each step's
  ``queried`` flag, ``answer`` (+1 / -1 / 0), ``abstract_state`` and ``query_id`` (the
  responses export's id; -1 where nobody was asked). A labelled step is one with
  ``queried`` set: a study has as many as its responses export has answers to learner
  queries.
- preference: the trajectory pool the trials showed fragments of, one episode per
  trajectory, and the answers, each with both fragments' trajectory ids (episode ids),
  start and end rows.

Every answered query, catch queries included (``catch``, ``expected_answer``, ``correct``),
is a row of the answers table (``answers.parquet``). The Minari dataset keeps the study's
configuration (:func:`app.services.studies.study_document`) in its metadata under
``study``, the preference answers under ``preferences`` and the catch queries' answers
under ``catch_queries``; each episode's metadata names its study, participant, trial,
condition, learner seed, code version and the participant's catch accuracy (NaN without
catch queries).

Layout under ``--out``: Minari's datasets folder (``MINARI_DATASETS_PATH=OUT
minari.load_dataset("dualguide-study-<id>-v0")``) with one dataset per study; Parquet:
``OUT/study-<id>/transitions.parquet`` (one row per step: its episode, the episode's
metadata, observation, action, reward, next observation, terminated, truncated and the
infos that came with the next observation) and ``OUT/study-<id>/answers.parquet``.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from app import guidance
from app.contracts.transitions import FOLDER, LAYOUT, DatasetEpisode
from app.core.errors import Invalid
from app.core.version import code_version
from app.models import Participant, StoredCheckpoint, Study, as_utc
from app.services.catch import catch_score
from app.services.studies import study_document, trial_seed

FORMATS = ("minari", "parquet")


@dataclass
class StudyDataset:
    """One study's episodes, answers and metadata, ready to be written."""

    study_id: int
    dataset_id: str
    observation_space: Any
    action_space: Any
    episodes: list[DatasetEpisode] = field(default_factory=list)
    answers: list[dict[str, Any]] = field(default_factory=list)
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def labelled_steps(self) -> int:
        """Steps a person answered at (evaluative studies)."""
        return sum(
            int(np.sum(ep.infos["queried"])) for ep in self.episodes if "queried" in ep.infos
        )


def dataset_id(study: Study) -> str:
    """The Minari id of a study's dataset."""
    return f"dualguide-study-{study.id}-v0"


def study_dataset(db: Session, study: Study, settings: Any) -> StudyDataset:
    """Gather a study's dataset: its episodes (per its guidance type) and its answers."""
    kind = guidance.get(study.guidance)
    episodes: list[DatasetEpisode] = []
    spaces: tuple[Any, Any] | None = None
    shown = kind.shown_episodes(study.task, settings)
    if shown is not None:
        episodes += shown.episodes
        spaces = (shown.observation_space, shown.action_space)
    answers: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="dualguide-export-") as scratch:
        for participant in _participants(db, study):
            accuracy = catch_score(participant.trials).accuracy
            for trial in participant.trials:
                about = _trial_facts(participant, trial, accuracy)
                folder = _checkpoint_folder(db, settings, trial.id, Path(scratch))
                recorded = kind.recorded_episodes(folder) if folder is not None else None
                where: dict[int, tuple[int, int]] = {}
                if recorded is not None:
                    spaces = spaces or (recorded.observation_space, recorded.action_space)
                    where = _join(recorded.episodes, trial, about, first_id=len(episodes))
                    episodes += recorded.episodes
                answers += _answer_rows(kind, trial, about, where)
    if spaces is None:
        raise Invalid(f"study {study.id} has no recorded steps to export yet")
    metadata = {
        "study": {"id": study.id, **study_document(study)},
        "exported_by": code_version(),
        "scene_graph_names": list(_scene_graph_names(study.task)),
        "preferences": [a for a in answers if "a_trajectory" in a and not a["catch"]],
        "catch_queries": [a for a in answers if a["catch"]],
    }
    return StudyDataset(study.id, dataset_id(study), *spaces, episodes, answers, metadata)


def _join(
    episodes: list[DatasetEpisode], trial: Any, about: dict[str, Any], first_id: int
) -> dict[int, tuple[int, int]]:
    """Name a trial's episodes (``about``) and give each step its query's id (infos
    ``query_id``, -1 where none); where each learner step is: (episode id, index)."""
    query_ids = {q.step: q.id for q in trial.queries if not q.catch}
    where = {}
    for n, episode in enumerate(episodes):
        steps = episode.infos["step"].tolist()
        ids = [-1] + [query_ids.get(s, -1) for s in steps[1:]]  # (row 0: the reset)
        episode.infos["query_id"] = np.array(ids, dtype=np.int64)
        episode.metadata = {**about, **episode.metadata}
        where.update({s: (first_id + n, t) for t, s in enumerate(steps[1:])})
    return where


def _checkpoint_folder(db: Session, settings: Any, trial_id: int, scratch: Path) -> Path | None:
    """A trial's checkpoint folder with its step log: this machine's, or (a trial that ran
    on another node, ``app.workers.executor``) the copy its worker stored in the database,
    unpacked into ``scratch``. None: neither has a log."""
    local = settings.checkpoints_dir / str(trial_id)
    if (local / FOLDER / LAYOUT).exists():
        return local
    stored = db.get(StoredCheckpoint, trial_id)
    if stored is None:
        return None
    from app.contracts.trial_files import unpack_folder

    unpack_folder(stored.data, scratch / str(trial_id))
    return scratch / str(trial_id)


def _participants(db: Session, study: Study) -> list[Participant]:
    stmt = select(Participant).where(Participant.study_id == study.id)
    return list(db.scalars(stmt.order_by(Participant.number)))


def _trial_facts(participant: Participant, trial: Any, accuracy: float | None) -> dict[str, Any]:
    """The episode metadata that names where its steps came from (flat, no None)."""
    return {
        "study_id": participant.study_id,
        "participant": participant.number + 1,
        "participant_id": participant.id,
        "external_id": participant.external_id or "",
        "trial": trial.position + 1,
        "trial_id": trial.id,
        "condition": trial.condition.label,
        "algo": trial.condition.algo,
        "learner_seed": trial_seed(trial),
        "code_version": trial.code_version or "",
        "catch_accuracy": math.nan if accuracy is None else float(accuracy),
    }


def _answer_rows(
    kind: Any, trial: Any, about: dict[str, Any], where: dict[int, tuple[int, int]]
) -> list[dict[str, Any]]:
    rows = []
    for q in trial.queries:
        r = q.response
        if r is None:
            continue
        episode_id, index = (-1, -1) if q.catch else where.get(q.step, (-1, -1))
        rows.append(
            {
                **{k: about[k] for k in ("study_id", "participant", "trial", "trial_id")},
                "condition": about["condition"],
                "query_id": q.id,
                "query_seq": q.seq + 1,
                "kind": q.kind,
                "step": q.step,
                "episode_id": episode_id,
                "episode_index": index,
                "key": r.key,
                "answer": r.answer,
                "answered_at": as_utc(r.answered_at).isoformat(),
                "abstract_state": [int(v) for v in q.abstract_state or []],
                "catch": bool(q.catch),
                "expected_answer": q.expected_answer if q.catch else None,
                "correct": bool(r.answer == q.expected_answer) if q.catch else None,
                **kind.answer_columns(q.info),
            }
        )
    return rows


def _scene_graph_names(task: str) -> tuple[str, ...]:
    from sim.catalog import ALL_TASKS

    entry = ALL_TASKS.get(task)
    return entry.scene_graph_names if entry is not None else ()


# -- Minari ---------------------------------------------------------------------------
@contextmanager
def _minari_root(folder: Path) -> Iterator[None]:
    """Minari's datasets folder set to ``folder`` for the block (it reads the variable)."""
    before = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(folder)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = before


def write_minari(data: StudyDataset, out: Path) -> Path:
    """Write ``data`` as the Minari dataset ``data.dataset_id`` in the datasets folder
    ``out`` (replacing an earlier export of it); its folder."""
    import minari
    from minari.data_collector import EpisodeBuffer

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    buffers = [
        EpisodeBuffer(
            id=i,
            observations=ep.observations,
            actions=ep.actions,
            rewards=ep.rewards,
            terminations=ep.terminations,
            truncations=ep.truncations,
            infos=ep.infos,
        )
        for i, ep in enumerate(data.episodes)
    ]
    with tempfile.TemporaryDirectory(dir=out, prefix=".export-") as tmp, _minari_root(Path(tmp)):
        dataset = minari.create_dataset_from_buffers(
            dataset_id=data.dataset_id,
            buffer=buffers,
            observation_space=data.observation_space,
            action_space=data.action_space,
            algorithm_name="human-in-the-loop study (dualguide)",
            author="dualguide study server",
            code_permalink=data.metadata["exported_by"],
            description=f"Study {data.metadata['study']['name']!r}: steps and human answers",
        )
        dataset.storage.update_episode_metadata([ep.metadata for ep in data.episodes])
        dataset.storage.update_metadata(_plain(data.metadata))
        final = out / data.dataset_id
        if final.exists():
            shutil.rmtree(final)
        os.replace(Path(tmp) / data.dataset_id, final)
    return final


def _plain(value: Any) -> Any:
    """``value`` with NaN as None and numpy scalars as Python ones (Minari writes JSON)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


# -- Parquet --------------------------------------------------------------------------
def write_parquet(data: StudyDataset, out: Path) -> list[Path]:
    """Write ``data`` as ``transitions.parquet`` and ``answers.parquet`` in
    ``out/study-<id>/``; the two files."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder = Path(out) / f"study-{data.study_id}"
    folder.mkdir(parents=True, exist_ok=True)
    steps = pa.Table.from_pylist(list(_step_rows(data.episodes)))
    answers = pa.Table.from_pylist(data.answers)
    paths = [folder / "transitions.parquet", folder / "answers.parquet"]
    for table, path in zip((steps, answers), paths, strict=True):
        tmp = path.with_name(path.name + ".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    return paths


def _step_rows(episodes: list[DatasetEpisode]) -> Iterator[dict[str, Any]]:
    for episode_id, ep in enumerate(episodes):
        meta = _plain(ep.metadata)
        for t in range(len(ep)):
            row = {"episode_id": episode_id, "t": t, **meta}
            row.update(
                observation=ep.observations[t].tolist(),
                action=ep.actions[t].tolist(),
                reward=float(ep.rewards[t]),
                next_observation=ep.observations[t + 1].tolist(),
                terminated=bool(ep.terminations[t]),
                truncated=bool(ep.truncations[t]),
            )
            for name, values in ep.infos.items():
                value = values[t + 1]
                row[name] = value.tolist() if isinstance(value, np.ndarray) else value.item()
            yield row


# -- the command's entry point --------------------------------------------------------
def export_dataset(
    db: Session, fmt: str, out: Path, settings: Any, study_id: int | None = None
) -> list[str]:
    """Write the dataset of one study (or of every study) in format ``fmt``; a line per
    study saying what was written."""
    if fmt not in FORMATS:
        raise Invalid(f"unknown dataset format {fmt!r}; choose one of {', '.join(FORMATS)}")
    stmt = select(Study).order_by(Study.id)
    if study_id is not None:
        stmt = stmt.where(Study.id == study_id)
    lines = []
    for study in db.scalars(stmt).all():
        try:
            data = study_dataset(db, study, settings)
        except Invalid:
            if study_id is not None:
                raise
            lines.append(f"study {study.id}: nothing recorded yet")
            continue
        counts = (
            f"{len(data.episodes)} episodes, {sum(len(e) for e in data.episodes)} steps "
            f"({data.labelled_steps} labelled), {len(data.answers)} answers"
        )
        if fmt == "minari":
            write_minari(data, out)
            lines.append(f"study {study.id}: Minari dataset {data.dataset_id} ({counts})")
        else:
            paths = write_parquet(data, out)
            lines.append(f"study {study.id}: {', '.join(map(str, paths))} ({counts})")
    return lines

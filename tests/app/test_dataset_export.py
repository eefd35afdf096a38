"""``dualguide export --what dataset``: a finished demo study as a Minari dataset and as Parquet.

The demo study (``serve --demo``, real EF-50% / EF-25% / DREF learners on Reaching-Sim,
a short budget) is finished by one scripted participant (``dualguide bot``); its dataset
export is then loaded back with ``minari.load_dataset`` and pyarrow and checked against the
responses CSV export: one labelled step per answer, each pointing at its query.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np
import pytest

BUDGET = 30  # steps per trial


def test_demo_study_exports_as_minari_and_parquet(tmp_path, live_server, run_cli) -> None:
    data = tmp_path / "data"
    server = live_server(
        data,
        demo=True,
        learner_factory=None,
        demo_budget=BUDGET,
        demo_participants=1,
        eval_episodes=0,
    )
    (link,) = server.links()
    done = run_cli("bot", "--url", server.url, "--link", link, "--timeout", "400", timeout=450)
    assert done.returncode == 0, done.stdout + done.stderr
    server.stop()

    res = run_cli(*_export(data, "responses", tmp_path / "responses.csv"))
    assert res.returncode == 0, res.stderr
    responses = list(csv.DictReader((tmp_path / "responses.csv").open()))
    answered = {int(r["query_id"]): r for r in responses if r["key"]}
    assert answered and len(answered) == len(responses)  # a finished study: all answered

    minari_dir = tmp_path / "minari"
    res = run_cli(*_export(data, "dataset", minari_dir), "--format", "minari", "--study", "1")
    assert res.returncode == 0, res.stderr
    assert "dualguide-study-1-v0" in res.stdout
    dataset = _load_minari(minari_dir, "dualguide-study-1-v0")
    episodes = list(dataset.iterate_episodes())
    assert dataset.total_steps == 3 * BUDGET and len(episodes) >= 3
    labelled: dict[int, int] = {}  # query id -> answer of the step that carries it
    for episode in episodes:
        infos = episode.infos
        assert episode.observations.shape[0] == len(episode) + 1
        assert infos["queried"].shape[0] == len(episode) + 1 and not infos["queried"][0]
        assert episode.terminations[-1] or episode.truncations[-1]
        for i in np.flatnonzero(infos["queried"]):
            labelled[int(infos["query_id"][i])] = int(infos["answer"][i])
        assert np.all(infos["query_id"][~infos["queried"]] == -1)
    assert len(labelled) == len(answered)  # as many labelled steps as answers
    assert labelled == {q: int(r["answer"]) for q, r in answered.items()}
    meta = dataset.storage.metadata
    assert meta["study"]["name"] == "Demo: Reaching-Sim (evaluative)"
    assert [c["label"] for c in meta["study"]["conditions"]] == ["EF-50%", "EF-25%", "DREF"]
    first = dataset.storage.get_episode_metadata([0])
    assert {"participant", "trial_id", "condition", "learner_seed"} <= set(next(iter(first)))
    # a labelled step's abstract state is the one its query stored
    stored = {int(r["query_id"]): r["abstract_state"] for r in answered.values()}
    for episode in episodes:
        for i in np.flatnonzero(episode.infos["queried"]):
            g = "".join(str(int(v)) for v in episode.infos["abstract_state"][i])
            assert g == stored[int(episode.infos["query_id"][i])]

    parquet_dir = tmp_path / "parquet"
    res = run_cli(*_export(data, "dataset", parquet_dir), "--format", "parquet")
    assert res.returncode == 0, res.stderr
    import pyarrow.parquet as pq

    transitions = pq.read_table(parquet_dir / "study-1" / "transitions.parquet").to_pylist()
    assert len(transitions) == 3 * BUDGET
    labelled_rows = {r["query_id"]: r["answer"] for r in transitions if r["queried"]}
    assert labelled_rows == labelled
    answers = pq.read_table(parquet_dir / "study-1" / "answers.parquet").to_pylist()
    assert {a["query_id"] for a in answers} == set(answered)
    assert all(a["episode_id"] >= 0 and not a["catch"] for a in answers)

    # the worker's log of each trial: one file of records beside its layout and spaces
    logs = sorted((data / "checkpoints").glob("*/transitions"))
    assert len(logs) == 3
    names = ["layout.npy", "spaces.npz", "steps.bin"]
    assert all(sorted(p.name for p in log.iterdir()) == names for log in logs)


def _make_study(data: Path, kind: str, budget: int, catch_rate: float) -> str:
    """A one-participant Reaching-Sim study in the data folder's database; its token."""
    from app.core.config import Settings
    from app.db import make_engine, make_sessionmaker, upgrade_to_head
    from app.services.studies import StudySpec, create_study
    from tests import pg

    settings = Settings(data_dir=data, database_url=pg.url_for(data)).resolved()
    upgrade_to_head(settings.database_url)
    with make_sessionmaker(make_engine(settings.database_url))() as db:
        spec = StudySpec(
            name=kind, guidance=kind, budget=budget, n_participants=1, catch_rate=catch_rate
        )
        study = create_study(db, spec)
        db.commit()
        return study.participants[0].token


def _export(data: Path, what: str, out: Path) -> tuple[str, ...]:
    return ("export", "--data-dir", str(data), "--what", what, "--out", str(out))


def _load_minari(folder: Path, name: str):  # noqa: ANN202 (a MinariDataset)
    import minari

    before = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(folder)
    try:
        return minari.load_dataset(name)
    finally:
        if before is None:
            os.environ.pop("MINARI_DATASETS_PATH")
        else:
            os.environ["MINARI_DATASETS_PATH"] = before


def test_preference_study_exports_its_pool_and_both_trajectories(
    tmp_path, live_server, run_cli
) -> None:
    """A preference study's dataset: its pool's trajectories as episodes, every answer
    (catch queries included) naming both compared trajectories."""
    data = tmp_path / "data"
    token = _make_study(data, "preference", budget=3, catch_rate=0.5)
    env = {"DUALGUIDE_CACHE": str(tmp_path / "cache"), "DUALGUIDE_PREFERENCE_POOL_SIZE": "4"}
    server = live_server(
        data,
        learner_factory=None,
        preference_pool_size=4,
        max_concurrent_learners=1,
        cache=tmp_path / "cache",
    )
    done = run_cli("bot", "--url", server.url, "--link", token, "--timeout", "400", timeout=450)
    assert done.returncode == 0, done.stdout + done.stderr
    server.stop()

    cli_env = {k: v for k, v in os.environ.items() if not k.startswith("DUALGUIDE_")}
    cli_env.update(env)  # the export finds the pool the server's trials used
    out = tmp_path / "minari"
    res = run_cli(*_export(data, "dataset", out), "--format", "minari", env=cli_env)
    assert res.returncode == 0, res.stderr
    dataset = _load_minari(out, "dualguide-study-1-v0")
    assert dataset.total_episodes == 4  # the pool
    meta = dataset.storage.metadata
    preferences, catches = meta["preferences"], meta["catch_queries"]
    assert len(preferences) == 3 * 3 and catches
    for answer in preferences + catches:
        assert answer["answer"] in (0, 1)
        for side in "ab":
            assert 0 <= answer[f"{side}_trajectory"] < 4
            assert 0 <= answer[f"{side}_start"] < answer[f"{side}_end"]
    for episode in dataset.iterate_episodes():
        assert episode.observations.shape[0] == len(episode) + 1

    res = run_cli(*_export(data, "dataset", tmp_path / "pq"), "--format", "parquet", env=cli_env)
    assert res.returncode == 0, res.stderr
    import pyarrow.parquet as pq

    answers = pq.read_table(tmp_path / "pq" / "study-1" / "answers.parquet").to_pylist()
    assert len(answers) == len(preferences) + len(catches)
    assert all(a["a_trajectory"] >= 0 and a["b_trajectory"] >= 0 for a in answers)


def test_a_restarted_log_keeps_the_last_recording_of_each_step(tmp_path) -> None:
    """Steps a killed worker flushed after its last checkpoint are recorded again by its
    restart; the later record counts, a half-written one is cut, nothing flushed is lost."""
    from gymnasium.spaces import Box

    from app.contracts.transitions import RECORDS, TransitionLog, episodes_of_steps, read_steps

    space = Box(-1.0, 1.0, (2,))

    def take(log: TransitionLog, steps: range, mark: float) -> None:
        for s in steps:
            log.append(
                step=s,
                episode=0,
                episode_step=s,
                observation=np.full(2, s - 1.0),
                action=np.full(2, mark),
                reward=float(s),
                next_observation=np.full(2, float(s)),
                terminated=False,
                truncated=False,
                queried=s % 2 == 0,
                answer=1 if s % 2 == 0 else 0,
                abstract_state=np.array([s % 2, 1]),
            )

    first = TransitionLog(tmp_path, space, space)
    take(first, range(1, 6), 0.1)
    first.flush()
    take(first, range(6, 9), 0.1)
    first.flush()  # then killed before its checkpoint at step 8: resumed from step 5
    take(first, range(9, 10), 0.1)  # never flushed: lost, and taken again
    with open(tmp_path / RECORDS, "ab") as fh:
        fh.write(b"half a record")  # killed while writing
    assert read_steps(tmp_path)["step"].tolist() == list(range(1, 9))
    again = TransitionLog(tmp_path, space, space)
    take(again, range(6, 12), 0.2)
    again.flush()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["layout.npy", "spaces.npz", "steps.bin"]
    steps = read_steps(tmp_path)
    assert steps["step"].tolist() == list(range(1, 12))
    assert steps["action"][:, 0].tolist() == pytest.approx([0.1] * 5 + [0.2] * 6)
    (episode,) = episodes_of_steps(steps)
    assert len(episode) == 11 and episode.truncations[-1] and not episode.terminations.any()
    assert episode.observations[:, 0].tolist() == list(range(0, 12))
    assert int(episode.infos["queried"].sum()) == 5


def test_a_trial_run_on_another_node_exports_from_its_stored_checkpoint(tmp_path) -> None:
    """A trial whose worker ran on another machine (Ray) left its step log only in the
    database's copy of its checkpoint folder: the export reads it from there."""
    from gymnasium.spaces import Box

    from app.contracts.transitions import FOLDER, TransitionLog
    from app.contracts.trial_files import pack_folder
    from app.core.config import Settings
    from app.db import make_engine, make_sessionmaker, upgrade_to_head
    from app.models import StoredCheckpoint
    from app.services.datasets import study_dataset
    from app.services.studies import StudySpec, create_study
    from tests import pg

    settings = Settings(data_dir=tmp_path / "data", database_url=pg.url_for(tmp_path / "data"))
    settings = settings.resolved()
    upgrade_to_head(settings.database_url)
    sessions = make_sessionmaker(make_engine(settings.database_url))
    remote = tmp_path / "node-b"  # the other node's checkpoint folder of trial 1
    log = TransitionLog(remote / FOLDER, Box(-1.0, 1.0, (2,)), Box(-1.0, 1.0, (2,)))
    for s in range(1, 8):
        log.append(
            step=s,
            episode=0 if s < 5 else 1,
            episode_step=s if s < 5 else s - 4,
            observation=np.zeros(2),
            action=np.ones(2),
            reward=1.0,
            next_observation=np.zeros(2),
            terminated=s == 4,
            truncated=False,
            queried=False,
            answer=0,
            abstract_state=np.zeros(3),
        )
    log.flush()
    with sessions() as db:
        spec = StudySpec(name="s", task="reaching-sim", budget=7, n_participants=1)
        study = create_study(db, spec)
        trial = study.participants[0].trials[0]
        db.add(StoredCheckpoint(trial_id=trial.id, data=pack_folder(remote)))
        db.commit()
        data = study_dataset(db, study, settings)
    assert [len(e) for e in data.episodes] == [4, 3]
    assert data.episodes[0].terminations[-1] and data.episodes[1].truncations[-1]
    assert {e.metadata["trial_id"] for e in data.episodes} == {trial.id}
    assert not (settings.checkpoints_dir / str(trial.id)).exists()

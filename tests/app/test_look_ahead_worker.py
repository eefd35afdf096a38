"""The worker's look-ahead in pieces: both answers, the other's clips drawn only with a spare core.

The real DRPL learner (a tiny Lunar-Lander pool) asks a teacher that behaves like the
web teacher: it takes ready clips for the query it is shown, drops the rest, then gives
the look-ahead its idle time before answering. The renderer is a stand-in that draws
flat frames and counts them (what is checked is which moments get drawn and which clip
files exist, not the pictures); clips are real H.264 files.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.workers.look_ahead import BOTH, LookAhead
from learners.preference import PreferenceLearner, PreferenceOracle, load_or_collect_pool, preset

TASK = "lunar-lander"


class CountingRenderer:
    """Flat 32x32 frames; counts the moments drawn."""

    fps = 10.0

    def __init__(self) -> None:
        self.drawn = 0

    def frames(self, snapshots: list) -> list[np.ndarray]:
        self.drawn += len(snapshots)
        return [np.full((32, 32, 3), 100, dtype=np.uint8) for _ in snapshots]


@pytest.fixture(scope="module")
def pool(tmp_path_factory):
    return load_or_collect_pool(
        TASK, n=6, seed=0, cache_dir=tmp_path_factory.mktemp("pools"), horizon=120, progress=False
    )


def config():
    return preset(TASK).with_(
        queries=6, queries_per_dimension=2, candidate_pairs=200, burnin=30, thin=3, num_samples=20
    )


class WebLikeTeacher(PreferenceOracle):
    """Takes ready clips like WebTeacher._store, then idles the look-ahead to its end."""

    def __init__(self, theta, box: list) -> None:
        super().__init__(theta)
        self.box = box
        self.log: list[dict] = []

    def compare(self, a, b):
        ahead: LookAhead = self.box[1]
        taken = [ahead.take(list(s.snapshots)) for s in (a, b)]
        for path in taken:
            if path is not None:
                path.unlink()  # "moved into place"
        ahead.discard()
        left_after_discard = sorted(ahead.folder.iterdir())
        branches = ahead.branches
        for _ in range(400):  # the person watches: idle time until the plan is done
            if ahead.work(0.05) > 0:
                break
        self.log.append(
            {
                "taken": sum(p is not None for p in taken),
                "left_after_discard": left_after_discard,
                "branches": ahead.branches - branches,
                "ready": len(list(ahead.folder.glob("*.mp4"))),
                "p0": self.box[0].first_preferred_probability(),
            }
        )
        return super().compare(a, b)


def run(pool, folder, spare: bool):
    theta = np.ones(pool.dim) / np.sqrt(pool.dim)
    box: list = []
    teacher = WebLikeTeacher(theta, box)
    learner = PreferenceLearner(TASK, "drpl", teacher, config(), seed=5, pool=pool)
    renderer = CountingRenderer()
    box += [learner, LookAhead(learner, renderer, folder, max_frames=25, spare=lambda: spare)]
    learner.run()
    return learner, teacher.log, box[1], renderer


def test_look_ahead_with_a_spare_core_prepares_both_answers(pool, tmp_path):
    (tmp_path / "ahead").mkdir()
    (tmp_path / "ahead" / "stale.mp4").write_bytes(b"x")  # a crashed worker's scratch
    learner, log, ahead, _ = run(pool, tmp_path / "ahead", spare=True)
    assert not (tmp_path / "ahead" / "stale.mp4").exists()
    assert [e["branches"] for e in log] == [2] * 6  # (the last query: branches, no next query)
    assert all(2 <= e["ready"] <= 4 for e in log[:-1]) and log[-1]["ready"] == 0
    assert [e["taken"] for e in log] == [0] + [2] * 5  # every later query's two clips were ready
    assert all(e["left_after_discard"] == [] for e in log)  # the other branch is deleted
    plain = PreferenceLearner(
        TASK,
        "drpl",
        PreferenceOracle(np.ones(pool.dim) / np.sqrt(pool.dim)),
        config(),
        seed=5,
        pool=pool,
    )
    plain.run()
    assert learner.answers == plain.answers
    assert ahead.clips == sum(e["ready"] for e in log)


def test_look_ahead_without_a_spare_core_draws_the_likely_answers_clips_only(pool, tmp_path):
    """Both answers' branches are computed (their chains in lockstep cost about one), but
    without a spare core only the likely answer's clips are drawn (here no clip cache has
    the other's)."""
    learner, log, ahead, renderer = run(pool, tmp_path / "ahead", spare=False)
    assert [e["branches"] for e in log] == [2] * 6
    assert all(e["ready"] <= 2 for e in log)
    answers = [a["answer"] for a in learner.answers]
    other = []
    for k, e in enumerate(log[1:], start=1):  # ready when the likely answer came
        likely = 0 if log[k - 1]["p0"] >= 0.5 else 1
        if answers[k - 1] == likely:
            assert e["taken"] == 2, (k, e, answers)
        else:
            other.append(e["taken"])
    # the other answer's query: only a clip it shares with the likely one's was ready
    assert other and min(other) < 2, (other, answers)
    assert renderer.drawn > 0
    assert ahead.clips == sum(e["ready"] for e in log)


class AnsweringMidBranchTeacher(PreferenceOracle):
    """Works the look-ahead until its branches are part way, then answers (as the web
    teacher's ``_wait`` does: ``finish`` before the answer is returned)."""

    def __init__(self, theta, box: list) -> None:
        super().__init__(theta)
        self.box = box
        self.log: list[dict] = []

    def compare(self, a, b):
        learner, ahead = self.box[0], self.box[1]
        ahead.discard()  # as the web teacher's _store, once the query is stored
        answer = super().compare(a, b)
        ahead.work(0.0)  # plans the pending query's answers (no piece in no time)
        for _ in range(50):
            if ahead._computing is not None:
                break
            next(ahead._plan)  # one piece
        for _ in range(2):  # part way into the chains
            next(ahead._plan)
        in_progress = ahead._computing
        branches = ahead.branches
        ahead.finish(answer)
        self.log.append(
            {
                "in_progress": in_progress,
                "answer": answer,
                "kept": sorted(learner._branches),
                "finished": ahead.branches - branches,
            }
        )
        return answer


@pytest.mark.parametrize("spare", [True, False])
def test_an_answer_finishes_the_branches_in_progress_and_keeps_its_own(
    pool, tmp_path, monkeypatch, spare
):
    from learners.preference import belief_models

    monkeypatch.setattr(belief_models, "MH_STEPS_PER_PIECE", 5)
    theta = np.ones(pool.dim) / np.sqrt(pool.dim)
    box: list = []
    teacher = AnsweringMidBranchTeacher(theta, box)
    learner = PreferenceLearner(TASK, "drpl", teacher, config(), seed=5, pool=pool)
    box += [learner, LookAhead(learner, CountingRenderer(), tmp_path / "a", spare=lambda: spare)]
    learner.run()
    plain = PreferenceLearner(TASK, "drpl", PreferenceOracle(theta), config(), seed=5, pool=pool)
    plain.run()
    assert learner.answers == plain.answers  # the same queries, whichever way
    assert np.array_equal(learner.belief.samples, plain.belief.samples)
    assert learner.rng.bit_generator.state == plain.rng.bit_generator.state
    mid = [e for e in teacher.log if e["in_progress"] is not None]
    assert len(mid) == len(teacher.log), "every answer came while the branches ran"
    for e in mid:  # the lockstep chains finished, then only the answer's query chosen
        assert e["in_progress"] == BOTH
        assert e["finished"] == 1 and e["kept"] == [e["answer"]]

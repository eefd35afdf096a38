"""Look-ahead of the preference learner: the same queries with and without it, and resumable."""

from __future__ import annotations

import json

import numpy as np
import pytest

from learners.preference import PreferenceLearner, PreferenceOracle, load_or_collect_pool, preset
from learners.preference.teachers import QuerySkipped

TASK = "lunar-lander"


@pytest.fixture(scope="module")
def pool(tmp_path_factory):
    # A real (tiny) pool from sim's Lunar-Lander, as in test_preference_learner.py.
    return load_or_collect_pool(
        TASK, n=8, seed=0, cache_dir=tmp_path_factory.mktemp("pools"), horizon=120, progress=False
    )


def config(order: str = "index"):
    return preset(TASK).with_(
        queries=9,
        queries_per_dimension=2,
        candidate_pairs=300,
        burnin=40,
        thin=4,
        num_samples=30,
        dimension_order=order,
    )


class LookingTeacher(PreferenceOracle):
    """The oracle, but while "watching" it lets the learner look ahead on the given answers.

    skip_at: query numbers it skips (QuerySkipped), to cover an answer without a branch.
    """

    def __init__(self, theta, learner_box: list, answers=(0, 1), skip_at=()):
        super().__init__(theta)
        self.box, self.answers, self.skip_at = learner_box, answers, set(skip_at)
        self.asked = 0
        self.branches: list = []

    def compare(self, a, b):
        learner = self.box[0]
        k = self.asked
        self.asked += 1
        for answer in self.answers:
            branch = learner.look_ahead(answer)
            assert branch is not None and branch.k == k
            assert learner.look_ahead(answer) is branch  # kept, not computed twice
            self.branches.append(branch)
        if k in self.skip_at:
            raise QuerySkipped()
        return super().compare(a, b)


def run(pool, order: str, answers=None, skip_at=()):
    theta = np.ones(pool.dim) / np.sqrt(pool.dim)
    box: list = []
    teacher = (
        LookingTeacher(theta, box, answers, skip_at)
        if answers is not None
        else LookingTeacher(theta, box, (), skip_at)
    )
    learner = PreferenceLearner(TASK, "drpl", teacher, config(order), seed=3, pool=pool)
    box.append(learner)
    learner.run()
    return learner, teacher


@pytest.mark.parametrize("order", ["index", "variance"])
@pytest.mark.parametrize("answers", [(0, 1), (1, 0), (1,)])
def test_look_ahead_asks_the_same_queries(pool, order, answers):
    plain, _ = run(pool, order, answers=None, skip_at={4})
    ahead, teacher = run(pool, order, answers=answers, skip_at={4})
    assert [a["a"] + a["b"] for a in ahead.answers] == [a["a"] + a["b"] for a in plain.answers]
    assert [a["answer"] for a in ahead.answers] == [a["answer"] for a in plain.answers]
    assert np.array_equal(ahead.belief.samples, plain.belief.samples)
    assert ahead.rng.bit_generator.state == plain.rng.bit_generator.state
    assert ahead.strategy.state_dict() == plain.strategy.state_dict()
    # the branch of the given answer predicted the query that was then asked
    used = [b for b in teacher.branches if b.answer == plain.answers[b.k]["answer"]]
    assert used, "some branch must have matched an answer"
    for b in used:
        if b.next_keys is not None:
            nxt = plain.answers[b.k + 1]
            assert [list(k) for k in b.next_keys] == [nxt["a"], nxt["b"]]
            assert b.next_segments[0].meta["query"] == b.k + 1


def test_other_answers_branch_differs_and_is_dropped(pool):
    ahead, teacher = run(pool, "index", answers=(0, 1))
    # both branches of a query exist; only one is adopted, the other never shows up
    k0 = [b for b in teacher.branches if b.k == 0]
    assert {b.answer for b in k0} == {0, 1}
    assert not np.array_equal(k0[0].belief.samples, k0[1].belief.samples)
    assert ahead._branches == {} and ahead.pending is None


def test_resume_with_a_planned_query(pool):
    """A checkpoint taken after an adopted branch holds the planned query; resuming asks it."""
    theta = np.ones(pool.dim) / np.sqrt(pool.dim)
    plain, _ = run(pool, "index", answers=None)
    box: list = []
    teacher = LookingTeacher(theta, box, (0, 1))
    part = PreferenceLearner(TASK, "drpl", teacher, config(), seed=3, pool=pool)
    box.append(part)
    for _ in range(4):
        part.step()
    assert part.planned is not None
    state = json.loads(json.dumps(part.state_dict()))  # what a worker stores
    assert state["planned"] == [plain.answers[4]["a"], plain.answers[4]["b"]]
    box2: list = []
    resumed = PreferenceLearner.from_state(state, LookingTeacher(theta, box2, (1,)), pool=pool)
    box2.append(resumed)
    resumed.teacher.asked = 4
    resumed.run()
    assert [a["a"] + a["b"] for a in resumed.answers] == [a["a"] + a["b"] for a in plain.answers]
    assert np.array_equal(resumed.belief.samples, plain.belief.samples)
    # an old checkpoint (no "planned") still loads and chooses the query itself
    old = {k: v for k, v in state.items() if k != "planned"}
    assert PreferenceLearner.from_state(old, teacher, pool=pool).planned is None


def test_look_ahead_needs_a_pending_query(pool):
    theta = np.ones(pool.dim) / np.sqrt(pool.dim)
    learner = PreferenceLearner(TASK, "drpl", PreferenceOracle(theta), config(), seed=3, pool=pool)
    assert learner.look_ahead(0) is None
    assert learner.first_preferred_probability() is None


def test_the_chain_in_pieces_is_the_chain(pool, monkeypatch):
    """The MH chain run in pieces pauses within it and leaves every bit as run at once."""
    from learners.preference import belief_models

    monkeypatch.setattr(belief_models, "MH_STEPS_PER_PIECE", 7)
    theta = np.ones(pool.dim) / np.sqrt(pool.dim)
    learner = PreferenceLearner(TASK, "drpl", PreferenceOracle(theta), config(), seed=3, pool=pool)
    for _ in range(3):
        learner.step()
    belief = learner.belief
    state = belief.rng.bit_generator.state
    start = belief.mean
    whole = belief.create_samples(start)
    after_whole = belief.rng.bit_generator.state
    belief.rng.bit_generator.state = state
    pieces = belief.sample_pieces(start)
    pauses = 0
    while True:
        try:
            next(pieces)
            pauses += 1
        except StopIteration as stop:
            in_pieces = stop.value
            break
    steps = belief.burnin + belief.thin * belief.num_samples
    assert pauses == steps // 7
    assert np.array_equal(in_pieces, whole)
    assert belief.rng.bit_generator.state == after_whole


class StoppingTeacher(PreferenceOracle):
    """Starts a look-ahead branch of either answer, stops it part way, then answers."""

    def __init__(self, theta, learner_box: list, pieces: int):
        super().__init__(theta)
        self.box, self.pieces = learner_box, pieces
        self.left: list[bool] = []

    def compare(self, a, b):
        learner = self.box[0]
        for answer in (0, 1):
            branch = learner.look_ahead_pieces(answer)
            for _ in range(self.pieces):
                next(branch)
            branch.close()  # the answer came: dropped part way
            self.left.append(answer in learner._branches)
        return super().compare(a, b)


def test_a_branch_stopped_part_way_keeps_nothing(pool, monkeypatch):
    from learners.preference import belief_models

    monkeypatch.setattr(belief_models, "MH_STEPS_PER_PIECE", 10)
    plain, _ = run(pool, "index", answers=None)
    theta = np.ones(pool.dim) / np.sqrt(pool.dim)
    box: list = []
    teacher = StoppingTeacher(theta, box, pieces=3)
    learner = PreferenceLearner(TASK, "drpl", teacher, config(), seed=3, pool=pool)
    box.append(learner)
    learner.run()
    assert teacher.left and not any(teacher.left)  # nothing kept of a stopped branch
    assert learner.answers == plain.answers
    assert np.array_equal(learner.belief.samples, plain.belief.samples)
    assert learner.rng.bit_generator.state == plain.rng.bit_generator.state


class BothWaysTeacher(PreferenceOracle):
    """Computes both branches alone and then in lockstep, and records both."""

    def __init__(self, theta, learner_box: list):
        super().__init__(theta)
        self.box = learner_box
        self.pairs: list[tuple] = []

    def compare(self, a, b):
        from learners.preference.belief_models import drain

        learner = self.box[0]
        alone = {answer: learner.look_ahead(answer) for answer in (0, 1)}
        learner._branches = {}
        both = drain(learner.look_ahead_both_pieces())
        self.pairs.append((alone, both))
        return super().compare(a, b)


def test_both_branches_in_lockstep_are_the_branches_alone(pool, monkeypatch):
    """The lockstep chains leave each branch bit for bit as computed alone (12 answers:
    the likelihood's sums over the answers then run NumPy's pairwise blocks)."""
    from learners.preference import belief_models

    together = belief_models._lockstep_chain
    calls = []

    def counted(*args, **kwargs):
        calls.append(1)
        return (yield from together(*args, **kwargs))

    monkeypatch.setattr(belief_models, "_lockstep_chain", counted)
    theta = np.ones(pool.dim) / np.sqrt(pool.dim)
    box: list = []
    teacher = BothWaysTeacher(theta, box)
    cfg = config().with_(queries=13)
    learner = PreferenceLearner(TASK, "drpl", teacher, cfg, seed=4, pool=pool)
    box.append(learner)
    learner.run()
    plain = PreferenceLearner(TASK, "drpl", PreferenceOracle(theta), cfg, seed=4, pool=pool)
    plain.run()
    assert learner.answers == plain.answers
    assert len(teacher.pairs) == 13
    for alone, both in teacher.pairs:
        assert sorted(both) == [0, 1]
        for answer in (0, 1):
            x, y = alone[answer], both[answer]
            assert np.array_equal(x.belief.samples, y.belief.samples)
            assert x.belief.acceptance_rate == y.belief.acceptance_rate
            assert x.rng.bit_generator.state == y.rng.bit_generator.state
            assert x.next_keys == y.next_keys
            assert x.strategy.state_dict() == y.strategy.state_dict()
        assert not np.array_equal(both[0].belief.samples, both[1].belief.samples)
    assert len(calls) == 13  # the chains ran together, not one after the other


def test_lockstep_of_beliefs_that_are_not_copies_updates_each_alone(pool):
    from learners.preference.belief_models import drain, lockstep_update_pieces
    from learners.preference.data_types import Preference, PreferenceQuery

    theta = np.ones(pool.dim) / np.sqrt(pool.dim)
    learners = [
        PreferenceLearner(TASK, "drpl", PreferenceOracle(theta), config(), seed=s, pool=pool)
        for s in (1, 2)
    ]
    for learner in learners:
        learner.step()
    q = PreferenceQuery((0, 0, 5), (1, 0, 5), np.ones(pool.dim), np.zeros(pool.dim))
    expected = []
    for learner in learners:  # each alone, from a copy of its state
        b = copy_belief(learner.belief)
        b.update(Preference(q, 0))
        expected.append(b)
    beliefs = [learner.belief for learner in learners]
    drain(lockstep_update_pieces(beliefs, [Preference(q, 0), Preference(q, 0)]))
    for b, want in zip(beliefs, expected, strict=True):
        assert np.array_equal(b.samples, want.samples)
        assert b.acceptance_rate == want.acceptance_rate
        assert b.rng.bit_generator.state == want.rng.bit_generator.state


def copy_belief(belief):
    import copy

    out = copy.copy(belief)
    out.rng = np.random.Generator(type(belief.rng.bit_generator)())
    out.rng.bit_generator.state = belief.rng.bit_generator.state
    out.dataset = list(belief.dataset)
    out.samples = belief.samples.copy()
    return out

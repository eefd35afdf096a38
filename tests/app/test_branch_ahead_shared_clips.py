"""Before an evaluative learner trains, an answer without a branch finds its clip drawn.

A real Reaching-Sim DREF learner before it trains (SB3's ``learning_starts`` beyond the
trial), its look-ahead (:class:`BranchAhead`) driven as the web teacher drives it, with no
core to spare (four participants on two cores: only the most given answer's branch), and
the real clip renderer behind render-ahead's frame cache. At each query the test does
look-ahead pieces until the branch and its clip are done, then answers mostly T and Y
(the branch is U's). Checked: at every query after the first, the clip the web teacher
asks for was the ready one (its moments, read by content, are the branch's), so no query
drew a clip after its answer; and the queries are the plain learner's, bit for bit.
"""

from __future__ import annotations

from pathlib import Path

from app.workers.branch_ahead import BranchAhead
from app.workers.learners import SimClipRenderer
from app.workers.render_ahead import RenderAhead
from learners.evaluative.branching import Branches, Relay, learn_with_branches
from learners.evaluative.config import PRESETS
from learners.evaluative.learner import build_learner
from learners.teacher import BAD, GOOD, NO_FEEDBACK

TASK, ALGO, BUDGET, SEED = "reaching-sim", "dref", 14, 3
SCRIPT = [GOOD, BAD, NO_FEEDBACK, BAD, NO_FEEDBACK]


def _learner(teacher):  # noqa: ANN001, ANN202
    config = PRESETS[TASK].replace(total_steps=BUDGET, buffer_size=1000, learning_starts=500)
    return build_learner(TASK, ALGO, teacher, config, SEED)


class _Plain:
    wants_snapshots = False

    def __init__(self) -> None:
        self.asked: list[tuple[int, bytes]] = []

    def evaluate(self, query) -> int:  # noqa: ANN001
        self.asked.append((int(query.step), query.state.tobytes()))
        return SCRIPT[(len(self.asked) - 1) % len(SCRIPT)]


def test_an_answer_without_a_branch_finds_its_clip_drawn_before_training(
    tmp_path: Path,
) -> None:
    plain = _Plain()
    _learner(plain).learn(BUDGET)

    renderer = RenderAhead(SimClipRenderer(TASK))
    branches = Branches(lambda: _learner(Relay(None)), BUDGET)
    ahead = BranchAhead(
        branches,
        renderer,
        tmp_path / "ahead",
        max_frames=8,
        spare=lambda: False,  # no core to spare: one branch, the most given answer's
        build_after_s=0.0,
        start_after_s=0.0,
    )
    asked: list[tuple[int, bytes]] = []
    branched: list[list[int]] = []
    taken: list[bool] = []

    def ask(query) -> int:  # noqa: ANN001
        if asked:  # what the web teacher does first: this query's clip, ready or not
            moments = list(query.recent_snapshots)
            taken.append(ahead.take(moments) is not None)
            ahead.discard()
        asked.append((int(query.step), query.state.tobytes()))
        before = ahead.clips
        for _ in range(400):  # the participant watches: look-ahead pieces until done
            ahead.work(0.05)
            if ahead.clips > before or list(branches.ready_queries()) and not ahead._to_draw():
                break
        branched.append(sorted(branches.branches))
        return SCRIPT[(len(asked) - 1) % len(SCRIPT)]

    learn_with_branches(_learner(Relay(None)), branches, ask, lambda record: None)

    assert asked == plain.asked  # the plain learner's queries, bit for bit
    assert len(asked) >= 4
    assert all(len(b) <= 1 for b in branched), branched  # one branch a query
    answers = [SCRIPT[i % len(SCRIPT)] for i in range(len(asked) - 1)]
    assert {BAD, NO_FEEDBACK} & set(answers)  # answers without a branch of their own
    assert branches.adopted < len(answers)
    assert taken == [True] * (len(asked) - 1), taken  # every clip was ready
    assert renderer.hits > 0

"""The one teacher seam and the guidance registry: ``Teacher.ask`` with a query type per
guidance type, and a type that joins the server from outside (``app.guidance.register``).

A small type defined here (``tally``: one clip, keys A / B) stands for a plugin's: it
joins the catalog, the study form's defaults and the pages' template path, and the real
web teacher stores its query, waits for the answer committed by another connection and
checks it against the answers the query allows.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from sqlalchemy import select

from app import guidance
from app.contracts.protocol import SurveyQuestion
from app.db import make_engine, make_sessionmaker, upgrade_to_head
from app.deps import templates
from app.guidance.base import ConditionPreset, GuidanceType, Key
from app.models import Query
from app.workers.web_teacher import WebTeacher
from learners import catalog
from learners.preference.teachers import PreferenceOracle
from learners.teacher import (
    BuiltInTeacher,
    EvaluativeQuery,
    PreferenceQuery,
    Segment,
    Teacher,
    TeacherError,
)
from tests.studies import answer_when_stored, leased_trial

TALLY = "tally"


class TallyQuery:
    """One clip, answered 1 (A) or 2 (B)."""

    kind: ClassVar[str] = TALLY
    answers: ClassVar[tuple[int, ...]] = (1, 2)
    stops_at_step: ClassVar[bool] = False
    abstract_state: ClassVar[None] = None

    def __init__(self, snapshots: list[int], step: int = 0) -> None:
        self.snapshots, self.step = snapshots, step

    @property
    def clips(self) -> list[list[int]]:
        return [self.snapshots]

    def record(self) -> dict[str, Any]:
        return {"n": np.int64(len(self.snapshots))}  # (numpy: stored as plain JSON)


def _tally(folder: Path | None = None, **changes: Any) -> GuidanceType:
    attrs: dict[str, Any] = {
        "name": TALLY,
        "title": "Tally (A / B)",
        "keys": (Key("A", 1, "one", "One", "good"), Key("B", 2, "two", "Two", "neutral")),
        "budget_unit": "queries",
        "conditions": (ConditionPreset("Count", "count"), ConditionPreset("Guess", "guess")),
        "clips": 1,
        "shows_motion": False,
        "ask": "Which?",
        "survey_item": SurveyQuestion("I", "q", "low", "high"),
        "measures": (),
        "catalog_entry": catalog.GuidanceAlgos(TALLY, ("count", "guess"), budget=4),
        "template_folder": folder,
        "instructions": lambda self, task: f"tally {task}",
        **changes,
    }
    return type("Tally", (GuidanceType,), attrs)()


@pytest.fixture
def tally(tmp_path: Path) -> Iterator[GuidanceType]:
    folder = tmp_path / "tally-templates"
    (folder / "guidance").mkdir(parents=True)
    (folder / "guidance" / f"{TALLY}.html").write_text("{% macro stage(kind) %}T{% endmacro %}")
    kind = guidance.register(_tally(folder))
    try:
        yield kind
    finally:
        guidance.unregister(TALLY)


class DotRenderer:
    fps = 10.0

    def frames(self, snapshots: list) -> list[np.ndarray]:
        return [np.full((32, 32, 3), 10 * int(s) % 255, dtype=np.uint8) for s in snapshots or [0]]


def test_the_built_in_queries_allow_exactly_their_types_answers() -> None:
    for query_type in (EvaluativeQuery, PreferenceQuery):
        kind = guidance.get(query_type.kind)
        assert set(query_type.answers) == set(kind.key_answers().values())
    seg = Segment(np.zeros((2, 3)), np.zeros((2, 2)), np.array([1.0, 0]), snapshots=[3, 4])
    other = Segment(np.zeros((2, 3)), np.zeros((2, 2)), np.array([0.0, 1]), meta={"step": 9})
    pair = PreferenceQuery(other, seg)
    assert pair.clips == [[], [3, 4]] and pair.step == 9
    assert pair.record()["features_b"] == [1.0, 0.0]
    query = EvaluativeQuery(5, np.zeros(3), np.zeros(2), np.zeros(2, bool), [1, 2], {"e": 1})
    assert query.clips == [[1, 2]] and query.record() == {"e": 1}


def test_synthetic_teachers_answer_ask_through_their_methods() -> None:
    oracle = PreferenceOracle(np.array([1.0, 0.0]))
    better = Segment(np.zeros((2, 3)), np.zeros((2, 2)), np.array([2.0, 0]))
    worse = Segment(np.zeros((2, 3)), np.zeros((2, 2)), np.array([-1.0, 0]))
    assert isinstance(oracle, Teacher)
    assert oracle.ask(PreferenceQuery(worse, better)) == oracle.compare(worse, better) == 1
    assert oracle.ask(PreferenceQuery(better, worse)) == 0
    with pytest.raises(TeacherError, match="cannot answer a tally query"):
        BuiltInTeacher().ask(TallyQuery([1]))


def test_a_registered_type_joins_the_catalog_the_form_and_the_templates(tally) -> None:
    assert guidance.get(TALLY) is tally and TALLY in guidance.TYPES
    assert TALLY in catalog.GUIDANCE_TYPES
    assert tally.algos == ("count", "guess")
    assert tally.default_budget("reaching-sim") == 4
    assert tally.params("reaching-sim", "count", None) == {}
    with pytest.raises(catalog.UnknownAlgorithm):
        tally.check_algo("drpl")
    assert tally.page_data() == {
        "keys": ["A", "B"],
        "ask": "Which?",
        "shows_motion": False,
        "clips": 1,
    }
    assert templates.env.get_template(tally.partial).module.stage(tally) == "T"
    guidance.unregister(TALLY)
    assert TALLY not in guidance.TYPES and TALLY not in catalog.GUIDANCE_TYPES
    assert TALLY not in catalog.STUDY_ALGOS
    guidance.register(tally)  # (for the fixture's unregister)


def test_register_refuses_what_the_server_cannot_show(tally) -> None:
    assert guidance.register(tally) is tally  # the same object again: nothing changes
    with pytest.raises(ValueError, match="registered already"):
        guidance.register(_tally())
    bad = {
        "each a different one": {"keys": (Key("A", 1, "", "", ""), Key("A", 2, "", "", ""))},
        "1 to 2": {"clips": 3},
        "not in learners.catalog": {"catalog_entry": None},
    }
    for problem, changes in bad.items():
        with pytest.raises(ValueError, match=problem):
            guidance.register(_tally(name="other", **changes))
    assert "other" not in guidance.TYPES and "other" not in catalog.ALGOS
    with pytest.raises(ValueError, match="in the catalog already"):
        catalog.register_guidance(catalog.GuidanceAlgos(catalog.PREFERENCE, ("x",), budget=1))


def test_a_plugin_that_cannot_load_is_named_in_the_error() -> None:
    with pytest.raises(guidance.GuidancePluginError, match="DUALGUIDE_GUIDANCE_PLUGINS.*no_such"):
        guidance.load_plugins("no_such_plugin_module")
    with pytest.raises(guidance.GuidancePluginError, match="has no GUIDANCE"):
        guidance.load_plugins(" json ")
    assert guidance.load_plugins(" , ") == []


def _answer_when_asked(url: str, trial_id: int, seq: int, answer: int) -> threading.Thread:
    """A web process committing ``answer`` to the trial's query ``seq`` once it is stored."""
    web = make_sessionmaker(make_engine(url))

    def commit() -> None:
        answer_when_stored(web, trial_id, seq, answer)

    thread = threading.Thread(target=commit)
    thread.start()
    return thread


def test_the_web_teacher_asks_any_registered_type(tally, tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'seam.db'}"
    upgrade_to_head(url)
    sessions = make_sessionmaker(make_engine(url))
    trial_id = leased_trial(sessions, "seam")
    teacher = WebTeacher(
        sessions, trial_id, "lease", tmp_path / "clips", DotRenderer(), poll_s=0.05
    )

    answering = _answer_when_asked(url, trial_id, 0, 2)
    assert teacher.ask(TallyQuery([1, 2, 3], step=7)) == 2
    answering.join()
    with sessions() as db:
        row = db.scalar(select(Query).where(Query.trial_id == trial_id, Query.seq == 0))
        assert (row.kind, row.step, row.info, row.clip_path_b) == (TALLY, 7, {"n": 3}, None)
        assert (tmp_path / "clips" / row.clip_path).stat().st_size > 0

    answering = _answer_when_asked(url, trial_id, 1, 5)  # (a key the query does not allow)
    with pytest.raises(TeacherError, match="answer 5 to a tally query is none of 1, 2"):
        teacher.ask(TallyQuery([4]))
    answering.join()

    class TwoClips(TallyQuery):
        @property
        def clips(self) -> list[list[int]]:
            return [self.snapshots, self.snapshots]

    with pytest.raises(TeacherError, match="shows 1 to 1 clips, this one 2"):
        teacher.ask(TwoClips([1]))

    class Unknown(TallyQuery):
        kind = "nobody-registered-this"

    with pytest.raises(TeacherError, match="unknown guidance type 'nobody-registered-this'"):
        teacher.ask(Unknown([1]))


def test_a_type_without_catch_queries_gets_no_catch_plan(tally) -> None:
    from types import SimpleNamespace

    from app.workers.catch import CatchPlan
    from app.workers.run_trial import catch_plan

    factory = SimpleNamespace(__name__="f", catch_source=lambda spec, learner: None)
    assert catch_plan(factory, SimpleNamespace(guidance=TALLY, seed=1), None, 0.3) is None
    built_in = SimpleNamespace(guidance=EvaluativeQuery.kind, seed=1)
    assert isinstance(catch_plan(factory, built_in, None, 0.3), CatchPlan)

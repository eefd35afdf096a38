"""What the study server must know about a guidance type: the shape every type module fills.

A guidance type (evaluative feedback, pairwise preference, ...) is one unit: one learner
package (``learners/<type>/``), one module here subclassing :class:`GuidanceType`, and one
template partial (``templates/guidance/<type>.html``, macros ``legend``, ``stage`` and
``answers``). The rest of the server asks the type object (``app.guidance.get(name)``)
and never compares the type's name.

A type from outside the product (a plugin module, :func:`app.guidance.register`) declares
here as well what the catalog lists for the built-in ones (``catalog_entry``: algorithms,
their parameters, the default budget) and the folder its partial is in
(``template_folder``); its learner asks through ``Teacher.ask`` with a query type of its
own (:class:`learners.teacher.GuidanceQuery`), whose ``kind`` is the type's name.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from app.contracts import protocol
from app.contracts.measures import Measure
from app.contracts.spec import CatchQuery, CatchSource, TrialLearner, TrialSpec
from app.contracts.transitions import RecordedEpisodes
from learners import catalog
from learners.teacher import Teacher


@dataclass(frozen=True)
class Key:
    """A key a participant may press and the answer it commits (teacher conventions).

    key: the key ("U"); answer: what the teacher returns (+1); meaning: the legend line;
    button: the answer button's text; style: its CSS class (good / bad / neutral).
    """

    key: str
    answer: int
    meaning: str
    button: str
    style: str


@dataclass(frozen=True)
class ConditionPreset:
    """A default condition: the label participants' data is filed under and the learner algo."""

    label: str
    algo: str


class GuidanceType:
    """One guidance type as the server sees it (subclassed once per type).

    name: the type's id, stored with each study (one of ``learners.catalog.GUIDANCE_TYPES``)
        and the ``kind`` of its learners' queries.
    title: its option in the study form.
    keys: the keys a participant may press.
    budget_unit: what a trial's budget counts ("steps", "queries").
    conditions: the appendix's three conditions, in the order counterbalancing refers to.
    clips: clips a query shows (1 or 2).
    shows_motion: the page shows the robot's latest motion between queries.
    ask: the status line while the robot waits for the person.
    survey_item: question 2 of the post-completion survey (appendix 4.1 / 4.3).
    measures: the appendix's analysis measures for this type.
    counts_no_feedback: the trials export counts "no feedback" answers (NFC).
    shows_reward: the learned reward is shown after a trial and in the survey.
    acts_in_task: a trial acts in the task's environment (a real task's trial moves and
        holds the robot arm); False: it only shows recorded clips (preference: of the pool,
        which for a real task is collected on the arm beforehand).
    catch_queries: it makes known-answer catch queries (``catch_query``); False: a study's
        ``catch_rate`` asks none in its trials.
    caches_clips: its clips show recorded moments that other trials show too (a pool's),
        so a drawn clip is kept by content for them (``app.workers.clip_cache``).
    catalog_entry: the algorithms, parameters and default budget of a type the catalog
        does not list (a plugin's; ``app.guidance.register`` adds it); None: the catalog's.
    template_folder: a folder holding the type's partial as ``guidance/<name>.html`` (a
        plugin's; added to the pages' template search path); None: ``templates/``.
    """

    name: ClassVar[str]
    title: ClassVar[str]
    keys: ClassVar[tuple[Key, ...]]
    budget_unit: ClassVar[str]
    conditions: ClassVar[tuple[ConditionPreset, ...]]
    clips: ClassVar[int]
    shows_motion: ClassVar[bool]
    ask: ClassVar[str]
    survey_item: ClassVar[protocol.SurveyQuestion]
    measures: ClassVar[tuple[Measure, ...]]
    counts_no_feedback: ClassVar[bool] = False
    shows_reward: ClassVar[bool] = False
    acts_in_task: ClassVar[bool] = True
    catch_queries: ClassVar[bool] = False
    caches_clips: ClassVar[bool] = False
    catalog_entry: ClassVar[catalog.GuidanceAlgos | None] = None
    template_folder: ClassVar[Path | None] = None

    # -- configuration ------------------------------------------------------------------
    @property
    def algos(self) -> tuple[str, ...]:
        """The algorithms a condition may use (the catalog's list)."""
        return catalog.STUDY_ALGOS[self.name]

    @property
    def partial(self) -> str:
        """The template partial with this type's ``legend``, ``stage`` and ``answers``."""
        return f"guidance/{self.name}.html"

    def default_budget(self, task: str) -> int:
        """The per-trial budget of a study of ``task`` (Table 4 steps / Table 5 queries)."""
        return catalog.study_budget(task, self.name)

    def check_algo(self, algo: str) -> str:
        """``algo`` if this type has it (``learners.catalog.UnknownAlgorithm`` if not)."""
        return catalog.check_algo(self.name, algo, study=True)

    def params(self, task: str, algo: str, given: Mapping[str, object] | None) -> dict:
        """A condition's parameters, checked and typed, Table 4 / 5 defaults filled in."""
        return catalog.resolve_params(self.name, task, algo, given)

    def param_specs(self, algo: str) -> tuple[catalog.Param, ...]:
        """The parameters a condition running ``algo`` may set."""
        return catalog.params_of(self.name, algo)

    def instructions(self, task: str) -> str:
        """The appendix's instruction text for ``task`` (editable per study)."""
        raise NotImplementedError

    def key_answers(self) -> dict[str, int]:
        """Key -> the answer it commits."""
        return {k.key: k.answer for k in self.keys}

    def survey_questions(self, n_trials: int = 3) -> tuple[protocol.SurveyQuestion, ...]:
        """Questions 1-3 of the post-completion survey, with this type's question 2."""
        return protocol.survey_questions(self.survey_item, n_trials)

    def page_data(self) -> dict[str, Any]:
        """What the participant's page script needs about the type (its ``dg-data`` JSON)."""
        return {
            "keys": [k.key for k in self.keys],
            "ask": self.ask,
            "shows_motion": self.shows_motion,
            "clips": self.clips,
        }

    # -- queries and results -----------------------------------------------------------
    def query_features(self, info: Mapping[str, Any] | None) -> list[list[float]] | None:
        """Feature sums a query shows scripted participants (None: the type has none)."""
        return None

    def no_feedback_count(self, answers: Sequence[int]) -> int | str:
        """NFC for the trials export: "no feedback" answers, or "" where the type has none."""
        return sum(1 for a in answers if a == 0) if self.counts_no_feedback else ""

    def build_trial(self, spec: TrialSpec, teacher: Teacher) -> TrialLearner:
        """The trial's learner (resumed from its checkpoint if there is one)."""
        raise NotImplementedError

    def catch_query(self, source: CatchSource, rng: Any) -> CatchQuery:
        """A known-answer query of this type (``app.workers.catch``) from ``source``."""
        raise NotImplementedError

    # -- dataset export (``app.services.datasets``) --------------------------------------
    def recorded_episodes(self, checkpoint_dir: Path) -> RecordedEpisodes | None:
        """The episodes a trial's learner took in its task, as its worker recorded them in
        its checkpoint folder (None: this type's trials record none)."""
        return None

    def shown_episodes(self, task: str, settings: Any) -> RecordedEpisodes | None:
        """Episodes every trial of a study of ``task`` showed from (a preference pool), by
        the server's ``settings`` (None: none)."""
        return None

    def answer_columns(self, query_info: Mapping[str, Any] | None) -> dict[str, Any]:
        """What an answer's export row adds from its query's stored ``info`` (e.g. the
        compared trajectories' ids)."""
        return {}


def config_overrides(spec: TrialSpec) -> dict[str, Any]:
    """The learner-config fields the condition's parameters set (k -> rank_threshold ...)."""
    fields = {p.name: p.field for p in catalog.params_of(spec.guidance, spec.algo) if p.field}
    return {fields[name]: value for name, value in spec.params.items() if name in fields}

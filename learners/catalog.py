"""The catalog of guidance types, algorithms, default budgets and condition parameters.

Written once and importable without torch or the simulators (it imports only
:mod:`sim.catalog` and :mod:`learners.profiles`), so the learners' configs, the study
server's form and its API validation read the same lists. What it holds:

- the guidance types (:data:`EVALUATIVE`, :data:`PREFERENCE`, and any that
  :func:`register_guidance` adds) and the algorithms of each:
  evaluative ``sac``, ``dref`` and ``ef-<p>`` for any rate p in (0, 100] percent (the
  paper's EF-100/50/25 and the fixed rates EF-1.6/8.4/6.2 of its comparison at DREF's
  rate are instances); preference ``drpl``, ``drpl-ss``, ``random_fragment``,
  ``full_trajectory``;
- the per-trial budgets of a human study (:func:`study_budget`, from each task's
  profile in :mod:`learners.profiles`: Table 4's human-study training steps and Table 5's
  query counts);
- the parameters a study condition may set (:func:`params_of`), with Table 4 / 5 values
  as defaults: DREF's k and c, EF's p, the human-feedback weight lambda, DRPL's queries
  per dimension and fragment length (the per-task ones from the task's profile).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from learners.profiles import PROFILES, profile
from sim.catalog import (
    ALL_TASKS,
    LUNAR_LANDER,
    PLACING_REAL,
    PLACING_SIM,
    REACHING_REAL,
    REACHING_SIM,
    REAL_TASK_NAMES,
    REAL_TASKS,
    TASK_NAMES,
    TASKS,
    UnknownTask,
    offered,
    task,
    twin,
)

EVALUATIVE = "evaluative"
"""Evaluative feedback on what the robot just did (appendix section 2)."""
PREFERENCE = "preference"
"""Pairwise preference between two clips (appendix section 3)."""
GUIDANCE_TYPES: tuple[str, ...] = (EVALUATIVE, PREFERENCE)

SAC, DREF, EF_MATCH = "sac", "dref", "ef-match"
#: The named evaluative algorithms in report order: the paper's EF-100/50/25, ``ef-match``
#: (EF at the rate the same task's, seed's and budget's DREF run measured; simulation
#: only, its rate comes from that run) and the authors' EF at DREF's final rates.
EVALUATIVE_ALGOS: tuple[str, ...] = (
    DREF,
    "ef-100",
    "ef-50",
    "ef-25",
    EF_MATCH,
    "ef-1.6",
    "ef-8.4",
    "ef-6.2",
    SAC,
)
DRPL, DRPL_SS, RANDOM_FRAGMENT, FULL_TRAJECTORY = (
    "drpl",
    "drpl-ss",
    "random_fragment",
    "full_trajectory",
)
PREFERENCE_ALGOS: tuple[str, ...] = (DRPL, DRPL_SS, RANDOM_FRAGMENT, FULL_TRAJECTORY)

#: Algorithms per guidance type (evaluative: also any ``ef-<p>``).
ALGOS: dict[str, tuple[str, ...]] = {
    EVALUATIVE: EVALUATIVE_ALGOS,
    PREFERENCE: PREFERENCE_ALGOS,
}
#: Algorithms a study condition may use (``ef-match`` needs a DREF run's rate first).
STUDY_ALGOS: dict[str, tuple[str, ...]] = {
    EVALUATIVE: tuple(a for a in EVALUATIVE_ALGOS if a != EF_MATCH),
    PREFERENCE: PREFERENCE_ALGOS,
}

_EF = re.compile(r"^ef-(\d+(?:\.\d+)?)$")


class UnknownAlgorithm(ValueError):
    """An algorithm name that the guidance type does not have."""


class ParamError(ValueError):
    """A condition parameter that is unknown for its algorithm or out of its range."""


def ef_percent(algo: str) -> float | None:
    """The query rate p (percent) of an ``ef-<p>`` name, or None for any other name."""
    match = _EF.match(algo)
    if match is None:
        return None
    percent = float(match.group(1))
    return percent if 0.0 < percent <= 100.0 else None


def ef_name(percent: float) -> str:
    """The algorithm name of EF at ``percent`` (50 -> ``ef-50``, 1.6 -> ``ef-1.6``)."""
    return f"ef-{percent:g}"


#: The authors' EF runs at DREF's final query rates, per task (DESIGN.md, the paper's
#: figures; each profile's ``paper_rate``).
PAPER_RATE_ALGO: dict[str, str] = {
    p.name: ef_name(p.paper_rate) for p in PROFILES.values() if p.paper_rate is not None
}


def is_algo(guidance: str, algo: str, study: bool = False) -> bool:
    """Whether ``algo`` is an algorithm of ``guidance`` (``study``: one a condition may use)."""
    if guidance == EVALUATIVE and ef_percent(algo) is not None:
        return True
    return algo in (STUDY_ALGOS if study else ALGOS).get(guidance, ())


def check_algo(guidance: str, algo: str, study: bool = False) -> str:
    """``algo`` if it is one of ``guidance``'s algorithms, else :class:`UnknownAlgorithm`."""
    if guidance not in ALGOS:
        raise UnknownAlgorithm(
            f"unknown guidance type {guidance!r}; choose one of {', '.join(GUIDANCE_TYPES)}"
        )
    if not is_algo(guidance, algo, study):
        names = (STUDY_ALGOS if study else ALGOS)[guidance]
        extra = " or ef-<p> with p in (0, 100]" if guidance == EVALUATIVE else ""
        raise UnknownAlgorithm(
            f"algorithm {algo!r} is not a {guidance} algorithm"
            f"{' a study can use' if study else ''}; choose one of {', '.join(names)}{extra}"
        )
    return algo


# -- budgets -----------------------------------------------------------------------------
#: The profile field of a built-in type's per-trial budget: training steps (evaluative),
#: queries (preference).
_BUDGET_FIELD = {EVALUATIVE: "study_steps", PREFERENCE: "study_queries"}


def study_budget(task_name: str, guidance: str) -> int:
    """The default per-trial budget of a study of this task and guidance type (a built-in
    type's from the task's profile, a registered one's from its catalog entry)."""
    if guidance in _REGISTERED:
        return _REGISTERED[guidance].budget
    return getattr(profile(task_name), _BUDGET_FIELD[guidance])


# -- Table 4 / Table 5 values the conditions may change ------------------------------------
# (the per-task ones, DREF's k and c, DRPL's queries per dimension and the fragment length,
# are each task's profile's: learners.profiles)
#: Human-feedback weight: the actor maximises 0.1 Q + 0.9 H, i.e. lambda = 9 (Table 4).
LAMBDA_H = 9.0

Value = int | float


@dataclass(frozen=True)
class Param:
    """A parameter a study condition may set for its algorithm.

    name: its key in a condition's ``params`` ("k").
    kind: int or float (what the learner receives).
    low, high: the accepted range (inclusive; ``low_open``: low itself excluded).
    field: the learner-config field it sets ("" when it selects the algorithm: EF's p).
    default: its value for (task, algo) when the condition does not give it.
    doc: one line for the study form and error messages.
    """

    name: str
    kind: type
    low: float
    high: float
    field: str
    default: Callable[[str, str], Value]
    doc: str
    low_open: bool = False

    def check(self, value: object) -> Value:
        """``value`` as this parameter's type, or :class:`ParamError` saying what is wrong."""
        if isinstance(value, bool) or not isinstance(value, int | float | str):
            raise ParamError(f"{self.name} must be a number, got {value!r}")
        try:
            number = float(value)
        except ValueError:
            raise ParamError(f"{self.name} must be a number, got {value!r}") from None
        except OverflowError:  # an integer beyond any float (hundreds of digits)
            raise ParamError(
                f"{self.name} is out of range [{self.low:g}, {self.high:g}] ({self.doc})"
            ) from None
        if not math.isfinite(number):
            raise ParamError(f"{self.name} must be a finite number, got {value!r}")
        if self.kind is int and number != int(number):
            raise ParamError(f"{self.name} must be a whole number, got {value!r}")
        below = number <= self.low if self.low_open else number < self.low
        if below or number > self.high:
            left = "(" if self.low_open else "["
            raise ParamError(
                f"{self.name} = {value!r} is out of range {left}{self.low:g}, {self.high:g}] "
                f"({self.doc})"
            )
        return int(number) if self.kind is int else number


K = Param(
    "k", int, 0, 10_000, "rank_threshold", lambda t, a: profile(t).dref_k, "DREF's rank threshold"
)
C = Param("c", float, 0.0, 100.0, "ucb_c", lambda t, a: profile(t).dref_c, "DREF's UCB constant")
LAMBDA = Param(
    "lambda", float, 0.0, 1000.0, "lambda_h", lambda t, a: LAMBDA_H, "human-critic weight"
)
P = Param(
    "p",
    float,
    0.0,
    100.0,
    "",
    lambda t, a: ef_percent(a) or 100.0,
    "EF's query rate in percent",
    low_open=True,
)
QPD = Param(
    "queries_per_dimension",
    int,
    1,
    10_000,
    "queries_per_dimension",
    lambda t, a: profile(t).queries_per_dimension,
    "DRPL's queries per feature dimension",
)
FRAGMENT = Param(
    "fragment_length",
    int,
    1,
    1000,
    "fragment_length",
    lambda t, a: profile(t).fragment_length,
    "steps per fragment",
)

_PREFERENCE_PARAMS: dict[str, tuple[Param, ...]] = {
    DRPL: (QPD, FRAGMENT),
    DRPL_SS: (QPD,),
    RANDOM_FRAGMENT: (FRAGMENT,),
    FULL_TRAJECTORY: (),
}
#: The parameters of each algorithm, per guidance type listed by algorithm (evaluative's
#: follow from the algorithm's name: :func:`params_of`).
_PARAMS: dict[str, Mapping[str, tuple[Param, ...]]] = {PREFERENCE: _PREFERENCE_PARAMS}


def params_of(guidance: str, algo: str) -> tuple[Param, ...]:
    """The parameters a condition running ``algo`` may set."""
    check_algo(guidance, algo, study=True)
    if guidance in _PARAMS:
        return tuple(_PARAMS[guidance].get(algo, ()))
    if algo == DREF:
        return (K, C, LAMBDA)
    if ef_percent(algo) is not None:
        return (P, LAMBDA)
    return ()


def resolve_params(
    guidance: str, task_name: str, algo: str, given: Mapping[str, object] | None
) -> dict[str, Value]:
    """Every parameter of the condition: ``given`` checked and typed, the rest defaulted.

    Raises :class:`ParamError` for a parameter the algorithm does not have or a value out
    of range, and :class:`UnknownAlgorithm` / :class:`sim.catalog.UnknownTask` for names.
    """
    task(task_name)
    known = params_of(guidance, algo)
    names = [p.name for p in known]
    unknown = sorted(set(given or {}) - set(names))
    if unknown:
        offer = f"; it has {', '.join(names)}" if names else "; it has none"
        raise ParamError(f"{algo} has no parameter {', '.join(unknown)}{offer}")
    given = given or {}
    values = {
        p.name: p.check(given[p.name]) if p.name in given else p.default(task_name, algo)
        for p in known
    }
    named_rate = ef_percent(algo)
    if P.name in given and named_rate is not None and values[P.name] != named_rate:
        raise ParamError(
            f"{algo} asks at {named_rate:g} % by its name, but p = {values[P.name]:g}: give "
            f"the algorithm ef-{values[P.name]:g} or leave p out"
        )
    return values


# -- guidance types registered from outside the catalog -----------------------------------
@dataclass(frozen=True)
class GuidanceAlgos:
    """A guidance type the catalog does not list itself (a study-server plugin's, say):
    what the catalog answers for it.

    name: the type's id (a study's ``guidance``).
    algos: the algorithms its conditions may use, in the study form's order.
    budget: the default per-trial budget, for every task (in the type's budget unit).
    params: the parameters a condition may set, per algorithm (absent: none).
    """

    name: str
    algos: tuple[str, ...]
    budget: int
    params: Mapping[str, tuple[Param, ...]] = field(default_factory=dict)


_REGISTERED: dict[str, GuidanceAlgos] = {}


def register_guidance(entry: GuidanceAlgos) -> None:
    """Add a guidance type's algorithms, parameters and budget to the catalog's tables.

    Raises ValueError for a name the catalog has already, no algorithms, parameters of
    an algorithm the entry does not list, or a budget below 1.
    """
    global GUIDANCE_TYPES
    if entry.name in ALGOS:
        raise ValueError(f"guidance type {entry.name!r} is in the catalog already")
    if not entry.algos:
        raise ValueError(f"guidance type {entry.name!r} lists no algorithms")
    stray = sorted(set(entry.params) - set(entry.algos))
    if stray:
        raise ValueError(f"guidance type {entry.name!r}: parameters of unlisted {stray}")
    if entry.budget < 1:
        raise ValueError(f"guidance type {entry.name!r}: budget {entry.budget} is below 1")
    _REGISTERED[entry.name] = entry
    ALGOS[entry.name] = STUDY_ALGOS[entry.name] = tuple(entry.algos)
    _PARAMS[entry.name] = dict(entry.params)
    GUIDANCE_TYPES = (*GUIDANCE_TYPES, entry.name)


def unregister_guidance(name: str) -> None:
    """Remove a type :func:`register_guidance` added (KeyError for any other name)."""
    global GUIDANCE_TYPES
    del _REGISTERED[name]
    for table in (ALGOS, STUDY_ALGOS, _PARAMS):
        table.pop(name, None)
    GUIDANCE_TYPES = tuple(g for g in GUIDANCE_TYPES if g != name)


__all__ = [
    "ALGOS",
    "DREF",
    "EF_MATCH",
    "EVALUATIVE",
    "GUIDANCE_TYPES",
    "GuidanceAlgos",
    "PREFERENCE",
    "PAPER_RATE_ALGO",
    "SAC",
    "STUDY_ALGOS",
    "TASKS",
    "ALL_TASKS",
    "LUNAR_LANDER",
    "PLACING_REAL",
    "PLACING_SIM",
    "REACHING_REAL",
    "REACHING_SIM",
    "REAL_TASKS",
    "REAL_TASK_NAMES",
    "offered",
    "TASK_NAMES",
    "Param",
    "ParamError",
    "UnknownAlgorithm",
    "UnknownTask",
    "check_algo",
    "ef_name",
    "ef_percent",
    "is_algo",
    "params_of",
    "register_guidance",
    "resolve_params",
    "profile",
    "study_budget",
    "unregister_guidance",
    "twin",
]

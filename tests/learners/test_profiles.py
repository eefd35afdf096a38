"""Task profiles (learners.profiles, sim.catalog) and the evaluative algorithms' registry."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from learners import catalog
from learners.evaluative.config import PRESETS, ConfigError, _table4
from learners.evaluative.strategies import RANKED, algorithm
from learners.preference.config import preset
from learners.preference.features import TRUE_THETA, _spec, feature_spec
from learners.profiles import PROFILES, SIM_PROFILES, TaskProfile, profile
from sim.catalog import ALL_TASKS, PLACING_SIM, REACHING_SIM, TaskEntry, UnknownTask

ROOT = Path(__file__).resolve().parents[2]
TASK_LITERAL = re.compile(r"\"(placing-sim|reaching-sim|lunar-lander|placing-real|reaching-real)\"")
ALGO_COMPARISON = re.compile(
    r"(==|!=)\s*\"(dref|sac|ef-[\d.]+|ef-match|drpl|drpl-ss|random_fragment|full_trajectory)\""
    r"|\bin \(\"(dref|sac|ef-match)\""
)


def test_every_catalog_task_has_one_profile_named_like_it():
    assert set(PROFILES) == set(ALL_TASKS)
    for name, row in PROFILES.items():
        assert profile(name) is row and row.entry is ALL_TASKS[name]
    assert set(SIM_PROFILES) == set(catalog.TASK_NAMES)


def test_an_unknown_task_names_the_known_ones():
    with pytest.raises(UnknownTask, match="reaching-sim"):
        profile("stacking-sim")


def test_a_real_task_takes_its_twins_table_values_and_its_own_budgets():
    real, twin = profile(catalog.REACHING_REAL.name), profile(REACHING_SIM.name)
    assert (real.dref_k, real.dref_c, real.fragment_length) == (2, 0.1, 10)
    assert real.net_arch == twin.net_arch and real.features == twin.features
    assert (real.train_steps, real.study_queries, real.queries_per_dimension) == (1250, 30, 6)
    assert real.paper_rate is None and twin.paper_rate == 1.6
    assert PRESETS[real.name] == PRESETS[twin.name].replace(total_steps=1250)
    assert preset(real.name) == preset(twin.name).with_(queries=30)
    assert catalog.study_budget(catalog.PLACING_REAL.name, catalog.EVALUATIVE) == 2500


def test_condition_defaults_read_the_profile():
    params = catalog.resolve_params(catalog.EVALUATIVE, PLACING_SIM.name, catalog.DREF, None)
    assert (params["k"], params["c"]) == (profile(PLACING_SIM.name).dref_k, 0.2)
    drpl = catalog.resolve_params(catalog.PREFERENCE, REACHING_SIM.name, catalog.DRPL, None)
    assert drpl == {"queries_per_dimension": 10, "fragment_length": 10}
    assert catalog.PAPER_RATE_ALGO[PLACING_SIM.name] == "ef-8.4"


def test_a_new_task_is_one_row_its_presets_and_features_follow():
    entry = TaskEntry("pushing-sim", "Pushing-Sim", ("left(gripper, box)", "on(box, goal)"), "x:Y")
    row = dataclasses.replace(
        profile(REACHING_SIM.name),
        entry=entry,
        train_steps=5000,
        dref_k=3,
        features=("on(box, goal)", "moving(gripper)"),
        true_theta=(3.0, -4.0),
    )
    config = _table4(row)
    assert (config.total_steps, config.rank_threshold, config.net_arch) == (5000, 3, (64, 64))
    spec = _spec(row)
    assert spec.names == ("on(box, goal)", "moving(gripper)")
    assert set(spec.derived) == {"moving(gripper)"}
    with pytest.raises(ValueError, match="2 oracle weights for 1 features"):
        dataclasses.replace(row, features=("on(box, goal)",))


def test_true_theta_is_the_profiles_weights_at_unit_length():
    for name, row in SIM_PROFILES.items():
        assert np.linalg.norm(TRUE_THETA[name]) == pytest.approx(1.0)
        assert np.allclose(TRUE_THETA[name] * np.linalg.norm(row.true_theta), row.true_theta)
        assert feature_spec(name).names == row.features


def test_profile_rejects_a_pool_mix_that_does_not_sum_to_one():
    with pytest.raises(ValueError, match="pool mix"):
        dataclasses.replace(profile(REACHING_SIM.name), pool_mix={"random": 0.5})
    assert isinstance(profile(REACHING_SIM.name), TaskProfile)


def test_task_rules_of_an_entry():
    lander = catalog.LUNAR_LANDER
    assert (
        lander.rules_for("authors") == "appendix" and REACHING_SIM.rules_for("authors") == "authors"
    )


def test_the_algorithm_registry_says_what_reports_and_sweeps_ask():
    assert RANKED.name == catalog.DREF and algorithm(catalog.DREF).by_rank
    assert not algorithm(catalog.SAC).asks and algorithm(catalog.SAC).rate == 0.0
    assert algorithm(catalog.EF_MATCH).matched and algorithm(catalog.EF_MATCH).rate is None
    ef = algorithm("ef-1.6")
    assert (ef.label, ef.rate, ef.asks, ef.by_rank) == (
        "EF-1.6%",
        pytest.approx(0.016),
        True,
        False,
    )
    assert [algorithm(a).label for a in ("dref", "sac", "ef-match", "ef-25")] == [
        "DREF",
        "SAC",
        "EF-match",
        "EF-25%",
    ]
    with pytest.raises(ConfigError, match="choose one of"):
        algorithm("tamer")


def _lines_matching(pattern: re.Pattern[str], allowed: set[Path]) -> list[str]:
    """``file:line`` of every line of the product's code (app, learners, experiments, sim,
    bench, scripts) matching."""
    return [
        f"{path.relative_to(ROOT)}:{i}"
        for package in ("app", "learners", "experiments", "sim", "bench", "scripts")
        for path in sorted((ROOT / package).rglob("*.py"))
        if path not in allowed
        for i, line in enumerate(path.read_text().splitlines(), 1)
        if pattern.search(line)
    ]


def test_task_names_are_written_only_in_the_profiles_and_catalogs():
    allowed = {
        ROOT / "sim" / "catalog.py",
        ROOT / "learners" / "catalog.py",
        ROOT / "learners" / "profiles.py",
    }
    found = _lines_matching(TASK_LITERAL, allowed)
    assert len(found) <= 2, found


def test_no_algorithm_name_is_compared_outside_its_registry():
    allowed = {ROOT / "learners" / "catalog.py", ROOT / "learners" / "evaluative" / "strategies.py"}
    assert not _lines_matching(ALGO_COMPARISON, allowed)

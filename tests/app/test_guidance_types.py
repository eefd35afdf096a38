"""The guidance types as units: torch-free catalog, keys from the type, params to the learner."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from app import guidance
from app.contracts.spec import TrialSpec
from learners import catalog
from learners.profiles import profile

ROOT = Path(__file__).resolve().parents[2]


def test_catalog_and_guidance_types_import_without_torch_or_simulators() -> None:
    code = (
        "import sys; import learners.catalog, sim.catalog, app.guidance, app.services.studies;"
        "heavy = [m for m in ('torch', 'stable_baselines3', 'robosuite', 'mujoco', 'pandas')"
        " if m in sys.modules]; print(heavy)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]"


def test_every_type_has_its_keys_algorithms_and_partial() -> None:
    assert set(guidance.TYPES) == set(catalog.GUIDANCE_TYPES)
    for kind in guidance.TYPES.values():
        answers = kind.key_answers()
        assert len(answers) == len(kind.keys) >= 2
        assert len(set(answers.values())) == len(answers)  # each key its own answer
        assert {c.algo for c in kind.conditions} <= set(kind.algos)
        assert (ROOT / "templates" / kind.partial).is_file()
        assert [q.code for q in kind.survey_questions(4)] == ["E", "I", "C"]
        assert "four trials" in kind.survey_questions(4)[0].text
    assert catalog.EF_MATCH not in guidance.get(catalog.EVALUATIVE).algos
    with pytest.raises(catalog.UnknownAlgorithm, match="a study can use"):
        guidance.get(catalog.EVALUATIVE).check_algo(catalog.EF_MATCH)


def _spec(tmp_path: Path, kind: str, task: str, algo: str, budget: int, given: dict) -> TrialSpec:
    return TrialSpec(
        task=task,
        guidance=kind,
        algo=algo,
        budget=budget,
        seed=0,
        checkpoint_dir=tmp_path / "ckpt",
        params=guidance.get(kind).params(task, algo, given),
        eval_episodes=0,
        pool_size=4,
        pool_cache_dir=tmp_path / "pools",
    )


def test_preference_condition_params_reach_the_learner(tmp_path: Path) -> None:
    spec = _spec(
        tmp_path,
        catalog.PREFERENCE,
        "lunar-lander",
        catalog.DRPL,
        2,
        {"queries_per_dimension": 3, "fragment_length": "7"},
    )
    (tmp_path / "ckpt").mkdir()
    trial = guidance.get(spec.guidance).build_trial(spec, teacher=None)
    config = trial.learner.config
    assert (config.queries, config.queries_per_dimension, config.fragment_length) == (2, 3, 7)
    assert config.cache_dir == str(tmp_path / "pools") and config.pool_size == 4


def test_ef_condition_p_selects_the_learners_rate(tmp_path: Path) -> None:
    spec = _spec(tmp_path, catalog.EVALUATIVE, "reaching-sim", "ef-30", 5, {"p": 30, "lambda": 4})
    (tmp_path / "ckpt").mkdir()
    trial = guidance.get(spec.guidance).build_trial(spec, teacher=None)
    learner = trial.learner
    assert learner.algo == "ef-30" and learner.env.strategy.probability == pytest.approx(0.3)
    assert learner.config.lambda_h == pytest.approx(4.0)
    assert learner.config.rank_threshold == profile("reaching-sim").dref_k


def test_ef_condition_whose_p_contradicts_its_name_is_refused() -> None:
    with pytest.raises(catalog.ParamError, match="ef-50 asks at 50 % by its name, but p = 25"):
        catalog.resolve_params(catalog.EVALUATIVE, "reaching-sim", "ef-50", {"p": 25})
    assert (
        catalog.resolve_params(catalog.EVALUATIVE, "reaching-sim", "ef-50", {"p": "50"})["p"] == 50
    )

"""A study's preference trial learns from the shipped pool: its first trial collects nothing."""

import numpy as np

from app.contracts.spec import TrialSpec
from app.workers.learners import build
from learners.preference import PreferenceOracle
from learners.preference import pool as pool_module
from learners.preference.features import TRUE_THETA
from learners.preference.shipped import read_manifest

TASK = "lunar-lander"


def test_first_preference_trial_uses_the_shipped_pool(tmp_path, monkeypatch):
    def no_collection(*args, **kwargs):
        raise AssertionError("the study collected a pool that is shipped")

    monkeypatch.setattr(pool_module, "collect_pool", no_collection)
    monkeypatch.setenv("DUALGUIDE_CACHE", str(tmp_path / "cache"))  # an empty cache: cold
    spec = TrialSpec(TASK, "preference", "drpl", 2, seed=7, checkpoint_dir=tmp_path / "ck")
    spec.checkpoint_dir.mkdir()
    trial = build(spec, PreferenceOracle(TRUE_THETA[TASK]))
    shipped = read_manifest()["pools"][f"{TASK}_n120_h400_seed0_v2"]
    assert len(trial.learner.pool) == shipped["n"] == 120
    assert sum(len(t) for t in trial.learner.pool.trajectories) == shipped["steps"]
    result = trial.run(lambda info: None)
    assert len(result.theta) == len(shipped["feature_names"])
    assert np.isclose(np.linalg.norm(result.theta), 1.0)
    assert not (tmp_path / "cache").exists()

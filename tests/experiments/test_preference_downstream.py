"""The downstream reward wrapper pays theta^T phi(s, a), the arrival included (Eq. 2 per step)."""

import numpy as np
import pytest

from experiments.preference.downstream import LinearFeatureReward
from learners.preference import TRUE_THETA, feature_spec
from learners.preference.pool import make_env


def test_linear_feature_reward_matches_pooled_phi():
    task = "reaching-sim"
    theta = TRUE_THETA[task]
    env = LinearFeatureReward(make_env(task), theta, task)
    env.reset(seed=0)
    start = env.unwrapped.place([0.0, -0.14])  # just in front of the blue line
    env._obs = np.asarray(start, dtype=float)
    spec, names = feature_spec(task), env.unwrapped.scene_graph_names
    a = np.array([0.0, 1.0])  # 2.5 cm toward +y: into the target area
    phi0 = spec.phi(env.unwrapped.scene_graph(start, a)[None], start[None], a[None], names)[0]
    obs, r, term, trunc, info = env.step(a)
    assert term and info["is_success"] and info["env_reward"] == 1.0
    zero = np.zeros(2)
    phi1 = spec.phi(env.unwrapped.scene_graph(obs, zero)[None], obs[None], zero[None], names)[0]
    assert phi1[spec.names.index("inside(gripper, targetArea)")] == 1.0
    # r is summed step by step in the env; theta @ (phi0 + phi1) sums in another order.
    assert r == pytest.approx(float(theta @ (phi0 + phi1)), rel=1e-9, abs=1e-12)
    assert r > 0 > theta @ phi0  # the arrival pays for the step into it, which costs
    env.close()


def test_run_downstream_writes_one_row_per_reward_and_resumes(tmp_path):
    import json

    from experiments.preference.downstream import run_downstream
    from learners.preference import load_or_collect_pool, preset

    task = "lunar-lander"  # Box2D steps fast; the SAC budget is a smoke-test one
    pool = load_or_collect_pool(task, n=4, seed=0, cache_dir=tmp_path, horizon=60, progress=False)
    config = preset(task).with_(queries=4, candidate_pairs=100, burnin=20, thin=2, num_samples=20)
    kw = dict(config=config, pool=pool, eval_episodes=1)
    res = run_downstream(task, "drpl", [0], 150, tmp_path / "out", ("learned", "true"), **kw)
    rows = [json.loads(x) for x in (tmp_path / "out" / "downstream.jsonl").read_text().splitlines()]
    assert [r["reward"] for r in rows] == ["learned (drpl)", "true"]
    assert (
        rows[1]["alignment"] == pytest.approx(1.0, abs=1e-9) and -1.0 <= rows[0]["alignment"] <= 1.0
    )
    assert all(0.0 <= r["success_rate"] <= 1.0 and r["steps"] == 150 for r in rows)
    again = run_downstream(task, "drpl", [0], 150, tmp_path / "out", ("learned", "true"), **kw)
    assert len(again) == len(res) == 2  # the rerun trained nothing new
    assert len((tmp_path / "out" / "downstream.jsonl").read_text().splitlines()) == 2

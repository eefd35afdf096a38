"""Alignment sweeps write per-query CSVs, the learned theta and a plot, and resume."""

import json

import pandas as pd
from PIL import Image

from experiments.preference.sweep import run_sweep, summary
from learners.preference import load_or_collect_pool, preset


def test_sweep_outputs_and_resume(tmp_path):
    task = "lunar-lander"
    pool = load_or_collect_pool(
        task, n=6, seed=1, cache_dir=tmp_path / "p", horizon=80, progress=False
    )
    config = preset(task).with_(queries=6, candidate_pairs=200, burnin=40, thin=4, num_samples=30)
    methods, seeds = ["drpl", "random_fragment"], [0, 1]
    out = tmp_path / "out"
    df = run_sweep(task, methods, seeds, out, config=config, pool=pool, show_progress=False)
    csv = pd.read_csv(out / "alignment.csv")
    assert {"task", "method", "seed", "queries", "alignment"} <= set(csv.columns)
    assert len(csv) == len(methods) * len(seeds) * (config.queries + 1)
    assert sorted(csv["queries"].unique()) == list(range(config.queries + 1))
    assert csv["alignment"].between(-1, 1).all()
    assert set(csv["method"]) == set(methods)
    theta = json.loads((out / "theta.json").read_text())
    assert theta["feature_names"][0] == "above(lander, pad)"
    assert len(theta["runs"]["drpl"]["0"]) == len(theta["feature_names"])
    assert len(pd.read_csv(out / "theta.csv")) == len(methods) * len(seeds) * pool.dim
    with Image.open(out / "alignment.png") as im:
        assert im.size[0] > 300
    # a rerun finds every run finished and recomputes nothing
    stamp = (out / "runs" / "drpl_seed0_q6.csv").stat().st_mtime_ns
    df2 = run_sweep(task, methods, seeds, out, config=config, pool=None, show_progress=False)
    assert (out / "runs" / "drpl_seed0_q6.csv").stat().st_mtime_ns == stamp
    assert df2.equals(df)
    table = summary(df, [3, 6])
    assert set(table["queries"]) == {3, 6} and (table["n"] == 2).all()

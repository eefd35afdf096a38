"""``dualguide simulate``: summary columns, resumable runs, per-step logs (tiny budget)."""

import csv
import json

import pytest
from typer.testing import CliRunner

from app.cli import cli
from learners.evaluative.simulate import RunSpec, run_one

REQUIRED = [
    "task",
    "algo",
    "seed",
    "steps",
    "cumulative_reward",
    "success_rate",
    "feedback_fraction",
]


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_simulate_writes_summary_with_the_required_columns(tmp_path):
    args = [
        "simulate",
        "--task",
        "lunar-lander",
        "--algo",
        "dref,ef-25,sac",
        "--seeds",
        "1",
        "--steps",
        "120",
        "--out",
        str(tmp_path),
        "--preset",
        "lunar-lander-cpu",
        "--learning-starts",
        "60",
        "--net-arch",
        "16,16",
        "--batch-size",
        "16",
        "--eval-episodes",
        "1",
    ]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    task_dir = tmp_path / "lunar-lander"
    rows = _rows(task_dir / "summary.csv")
    assert set(REQUIRED) <= set(rows[0])
    assert [r["algo"] for r in rows] == ["dref", "ef-25", "sac"]
    assert all(r["task"] == "lunar-lander" and r["steps"] == "120" for r in rows)
    by_algo = {r["algo"]: r for r in rows}
    assert float(by_algo["sac"]["feedback_fraction"]) == 0.0
    assert 0.0 < float(by_algo["ef-25"]["feedback_fraction"]) < 0.6
    assert json.loads(by_algo["dref"]["overrides"])["net_arch"] == [16, 16]
    log = _rows(task_dir / "logs" / "dref_seed0.csv")
    assert [int(r["step"]) for r in log] == list(range(1, 121))
    assert float(log[-1]["cumulative_reward"]) == pytest.approx(
        float(by_algo["dref"]["cumulative_reward"])
    )
    for name in ("cumulative_reward.png", "reward_vs_queries.png", "curves.csv"):
        assert (task_dir / name).stat().st_size > 0
    # A rerun skips finished runs: the rows stay as they were.
    before = (task_dir / "runs" / "sac_seed0.json").read_text()
    assert CliRunner().invoke(cli, args).exit_code == 0
    assert (task_dir / "runs" / "sac_seed0.json").read_text() == before


def test_an_interrupted_run_resumes_from_its_checkpoint(tmp_path):
    spec = RunSpec(
        "lunar-lander",
        "ef-50",
        3,
        150,
        str(tmp_path),
        preset="lunar-lander-cpu",
        overrides={"learning_starts": 40, "net_arch": [16, 16], "batch_size": 16},
        eval_episodes=1,
        checkpoint_every=50,
    )

    def crash(key, step):
        if step == 100:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_one(spec, progress=crash)
    assert spec.checkpoint_path.exists() and not spec.row_path.exists()
    row = run_one(spec)
    assert row["steps"] == 150 and not spec.checkpoint_path.exists()
    steps = [int(r["step"]) for r in _rows(spec.log_path)]
    assert steps == list(range(1, 151))  # nothing lost, nothing twice

"""``dualguide simulate``: summary columns, resumable runs, per-step logs (tiny budget)."""

import csv
import json

import pytest
from typer.testing import CliRunner

from app.cli import cli
from experiments.evaluative.simulate import RunSpec, open_log, run_one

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


def _log(task_dir, key):
    """A finished run's per-step log (gzipped once the run has finished)."""
    assert (task_dir / "logs" / f"{key}.csv.gz").exists()
    assert not (task_dir / "logs" / f"{key}.csv").exists()
    with open_log(task_dir, key) as f:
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
    log = _log(task_dir, "dref_seed0")
    assert [int(r["step"]) for r in log] == list(range(1, 121))
    for r in rows:  # episodes, successes and misses are the per-step log's counts
        run_log = _log(task_dir, f"{r['algo']}_seed0")
        assert int(r["episodes"]) == sum(x["done"] == "1" for x in run_log) > 0
        assert int(r["successes"]) == sum(x["success"] == "1" for x in run_log)
        assert int(r["misses"]) == sum(x["miss"] == "1" for x in run_log)
        assert r["oracle_rule"] == ("none" if r["algo"] == "sac" else "sign-safe")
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
    steps = [int(r["step"]) for r in _log(spec.task_dir, spec.key)]
    assert steps == list(range(1, 151))  # nothing lost, nothing twice


def test_ef_match_asks_at_the_rate_its_dref_run_measured(tmp_path):
    """ef-match runs after DREF and takes p = DREF's queries / steps of the same seed."""
    args = [
        "simulate", "--task", "lunar-lander", "--algo", "ef-match,dref", "--seeds", "2",
        "--steps", "150", "--out", str(tmp_path), "--preset", "lunar-lander-cpu",
        "--learning-starts", "50", "--net-arch", "16,16", "--batch-size", "16",
        "--eval-episodes", "1", "--oracle-rule", "authors", "--rank-threshold", "1",
    ]  # fmt: skip
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    task_dir = tmp_path / "lunar-lander"
    rows = {(r["algo"], r["seed"]): r for r in _rows(task_dir / "summary.csv")}
    for seed in ("0", "1"):
        dref = json.loads((task_dir / "runs" / f"dref_seed{seed}.json").read_text())
        rate = dref["queries"] / dref["steps"]
        assert 0.0 < rate < 1.0
        match = rows[("ef-match", seed)]
        assert float(match["query_probability"]) == pytest.approx(rate)
        assert match["oracle_rule"] == "authors" and "rule=authors" in match["teacher"]
        # 150 Bernoulli(rate) draws: within 5 binomial sds of the matched rate.
        sd = (rate * (1 - rate) / 150) ** 0.5
        assert abs(float(match["feedback_fraction"]) - rate) < 5 * sd + 1e-9


def test_ef_match_without_a_finished_dref_run_is_refused(tmp_path):
    args = [
        "simulate", "--task", "lunar-lander", "--algo", "ef-match", "--seeds", "1",
        "--steps", "50", "--out", str(tmp_path), "--preset", "lunar-lander-cpu",
    ]  # fmt: skip
    result = CliRunner().invoke(cli, args)
    assert result.exit_code != 0
    assert "needs the finished DREF run" in str(result.exception)


def _tiny_oracle(path):
    """An untrained SAC of Lunar-Lander's spaces: an oracle no check would accept."""
    from stable_baselines3 import SAC

    from learners.evaluative.tasks import make_env

    SAC("MlpPolicy", make_env("lunar-lander"), policy_kwargs={"net_arch": [8, 8]}, seed=3).save(
        path
    )
    return path


def test_an_oracle_file_answers_instead_of_the_shipped_oracle(tmp_path):
    import torch as th

    from experiments.evaluative.simulate import make_teacher

    zip_path = _tiny_oracle(tmp_path / "rejected.zip")
    spec = RunSpec("lunar-lander", "ef-100", 0, 40, str(tmp_path), oracle_file=str(zip_path))
    mine = make_teacher(spec).model.policy.state_dict()
    shipped = make_teacher(RunSpec("lunar-lander", "ef-100", 0, 40, str(tmp_path)))
    assert mine.keys() == shipped.model.policy.state_dict().keys()
    assert mine["actor.latent_pi.0.weight"].shape == (8, 8)  # the file's [8, 8] nets, not [64, 64]
    from stable_baselines3 import SAC

    saved = SAC.load(zip_path, device="cpu").policy.state_dict()
    assert all(th.equal(mine[k], saved[k]) for k in saved)

    args = [
        "simulate", "--task", "lunar-lander", "--algo", "ef-100", "--seeds", "1",
        "--steps", "40", "--out", str(tmp_path / "out"), "--preset", "lunar-lander-cpu",
        "--learning-starts", "20", "--net-arch", "16,16", "--batch-size", "16",
        "--eval-episodes", "1", "--oracle-rule", "authors", "--oracle-file", str(zip_path),
    ]  # fmt: skip
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    (row,) = _rows(tmp_path / "out" / "lunar-lander" / "summary.csv")
    assert row["teacher"] == "oracle(file=rejected.zip, rule=authors, mistake=0.0, skip=0.0)"
    assert int(row["feedback_count"]) == 40


def test_a_missing_oracle_file_or_one_beside_the_exact_teacher_is_refused(tmp_path):
    base = [
        "simulate", "--task", "reaching-sim", "--algo", "ef-100", "--seeds", "1",
        "--steps", "10", "--out", str(tmp_path),
    ]  # fmt: skip
    result = CliRunner().invoke(cli, [*base, "--oracle-file", str(tmp_path / "none.zip")])
    assert result.exit_code != 0 and "no oracle file at" in result.output
    assert not (tmp_path / "reaching-sim").exists()
    zip_path = tmp_path / "some.zip"
    zip_path.write_bytes(b"PK")
    result = CliRunner().invoke(cli, [*base, "--oracle-file", str(zip_path), "--teacher", "exact"])
    assert result.exit_code != 0 and "--teacher oracle only" in result.output

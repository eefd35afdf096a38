"""Sweeps on Ray (``--ray``): the same files, rows and progress as the local pool, resumable.

Every Ray here runs in a private network namespace with loopback only (tests/netns.py).
"""

from __future__ import annotations

import csv
import json
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from app.cli import cli, with_optional_values
from experiments.evaluative.simulate import open_log
from tests.netns import CLI, run_in_netns

MUST_SHOW = ["--task", "reaching-sim", "--algo", "ef-50", "--seeds", "2", "--steps", "200"]


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()}


def test_ray_alone_means_a_local_ray_and_an_address_is_kept() -> None:
    assert with_optional_values(["simulate", "--ray", "--steps", "3"]) == [
        "simulate",
        "--ray",
        "local",
        "--steps",
        "3",
    ]
    assert with_optional_values(["simulate", "--ray"])[-1] == "local"
    assert with_optional_values(["simulate", "--ray", "10.0.0.1:6379"]).count("local") == 0


def test_simulate_on_local_ray_writes_the_pools_files_and_resumes(tmp_path: Path) -> None:
    done = run_in_netns(
        [*CLI, "simulate", *MUST_SHOW, "--ray", "--out", "out"], cwd=tmp_path, timeout=540
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
    task_dir = tmp_path / "out" / "reaching-sim"
    rows = _rows(task_dir / "summary.csv")
    assert [(r["algo"], r["seed"], r["steps"]) for r in rows] == [
        ("ef-50", "0", "200"),
        ("ef-50", "1", "200"),
    ]
    assert all(0.0 < float(r["feedback_fraction"]) < 1.0 for r in rows)
    assert "400/400" in done.stderr  # the progress bar saw every run's steps
    for seed in (0, 1):
        with open_log(task_dir, f"ef-50_seed{seed}") as f:
            assert [int(r["step"]) for r in csv.DictReader(f)] == list(range(1, 201))

    # the local pool writes exactly the same files for the same sweep
    local = CliRunner().invoke(cli, ["simulate", *MUST_SHOW, "--out", str(tmp_path / "pool")])
    assert local.exit_code == 0, local.output
    assert _files(task_dir) == _files(tmp_path / "pool" / "reaching-sim")
    assert list(_rows(tmp_path / "pool" / "reaching-sim" / "summary.csv")[0]) == list(rows[0])

    # a rerun finds both runs finished: nothing runs, the rows stay as they were
    stamps = {p: p.stat().st_mtime_ns for p in (task_dir / "runs").iterdir()}
    again = run_in_netns(
        [*CLI, "simulate", *MUST_SHOW, "--ray", "--out", "out"], cwd=tmp_path, timeout=540
    )
    assert again.returncode == 0, again.stderr[-3000:]
    assert {p: p.stat().st_mtime_ns for p in (task_dir / "runs").iterdir()} == stamps


RUNNER_AND_PREFERENCE = textwrap.dedent(
    """
    import json, sys
    from pathlib import Path
    import ray
    from learners.evaluative.ray_runner import RayRunner, init_ray
    from learners.preference import load_or_collect_pool, preset
    from experiments.preference.sweep import run_sweep

    out = Path(sys.argv[1])
    init_ray(None, num_cpus=2)

    def work(item, progress):
        for step in (1, 2, 3):
            progress(f"item{item}", step * item)  # (its last one in before the result)
        return (item, ray.get_runtime_context().get_assigned_resources())

    results, progress = {}, {}
    RayRunner().run(work, [1, 2, 3, 4], lambda i, r: results.__setitem__(i, r),
                    lambda k, s: progress.__setitem__(k, s))

    task = "lunar-lander"
    pool = load_or_collect_pool(task, n=6, seed=1, cache_dir=out / "p", horizon=80, progress=False)
    config = preset(task).with_(queries=5, candidate_pairs=100, burnin=40, thin=4, num_samples=30)
    for name, address in (("ray", "local"), ("serial", None)):
        run_sweep(task, ["drpl", "random_fragment"], [0, 1], out / name, config=config, pool=pool,
                  show_progress=False, ray_address=address)
    print(json.dumps({"results": results, "progress": progress,
                      "still_up": ray.is_initialized()}))
    """
)


def test_ray_runner_and_the_preference_sweep_on_ray(tmp_path: Path) -> None:
    code = [sys.executable, "-c", RUNNER_AND_PREFERENCE, str(tmp_path)]
    done = run_in_netns(code, cwd=tmp_path, timeout=540)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    # every item ran once as a task with one CPU; its last progress message arrived
    assert sorted(report["results"]) == ["1", "2", "3", "4"]
    assert all(r[1] == {"CPU": 1.0} for r in report["results"].values())
    assert report["progress"] == {f"item{i}": 3 * i for i in (1, 2, 3, 4)}
    assert report["still_up"]  # a Ray the caller started is left to the caller
    # the preference sweep on Ray computes what it computes in this process
    ray_runs = pd.read_csv(tmp_path / "ray" / "alignment.csv")
    serial = pd.read_csv(tmp_path / "serial" / "alignment.csv")
    assert len(ray_runs) == 2 * 2 * 6
    keys = ["method", "seed", "queries"]
    ray_runs, serial = ray_runs.sort_values(keys), serial.sort_values(keys)
    assert ray_runs[keys].values.tolist() == serial[keys].values.tolist()
    assert ray_runs["alignment"].to_numpy() == pytest.approx(serial["alignment"].to_numpy())
    assert _files(tmp_path / "ray") == _files(tmp_path / "serial")

"""The fidelity tables: values at matched step counts, query fractions per block, paired tests.

The runs are written by hand (rows and gzipped per-step logs in the sweep's layout), so every
expectation is computed here from the numbers put in.
"""

import csv
import gzip
import json
import math

import pytest

from experiments.evaluative.fidelity import (
    authors_reward,
    fidelity_section,
    mean_sd_ci,
    paired_test,
    query_fraction_table,
    read_curves,
)
from experiments.evaluative.simulate import LOG_COLUMNS

STEPS = 3000


def _write_run(task_dir, algo, seed, reward_every, query_every):
    """A run with reward 1 every ``reward_every`` steps (an episode success each time)."""
    (task_dir / "runs").mkdir(parents=True, exist_ok=True)
    (task_dir / "logs").mkdir(parents=True, exist_ok=True)
    rows, cum, queries = [], 0.0, 0
    for step in range(1, STEPS + 1):
        success = step % reward_every == 0
        queried = query_every > 0 and step % query_every == 0
        cum += float(success)
        queries += queried
        rows.append(
            {
                "step": step, "episode": 0, "reward": float(success), "cumulative_reward": cum,
                "queries": queries, "feedback": queries, "no_feedback": 0,
                "queried": int(queried), "label": 1 if queried else 0,
                "done": int(success), "success": int(success), "miss": 0,
            }
        )  # fmt: skip
    with gzip.open(task_dir / "logs" / f"{algo}_seed{seed}.csv.gz", "wt", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=LOG_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    row = {"task": task_dir.name, "algo": algo, "seed": seed, "steps": STEPS}
    (task_dir / "runs" / f"{algo}_seed{seed}.json").write_text(json.dumps(row))


@pytest.fixture
def task_dir(tmp_path):
    d = tmp_path / "reaching-sim"
    # DREF: a success every 10 / 20 / 25 steps; EF-100: every 50; ef-match: every 100.
    for seed, every in enumerate((10, 20, 25)):
        _write_run(d, "dref", seed, every, query_every=2 if seed == 0 else 4)
        _write_run(d, "ef-100", seed, 50, query_every=1)
        _write_run(d, "ef-match", seed, 100, query_every=4)
    return d


def test_values_at_matched_steps_come_from_the_logs(task_dir):
    curves = {(c.algo, c.seed): c for c in read_curves(task_dir)}
    # After 2,500 steps: 2500 // every successes, each worth 1.
    assert curves[("dref", 0)].at(2500) == (250.0, 250.0, 1250.0)
    assert curves[("dref", 2)].at(2500) == (100.0, 100.0, 625.0)
    assert curves[("dref", 1)].at(5000) is None  # past the run's end
    mean, sd, lo, hi = mean_sd_ci([250.0, 125.0, 100.0])
    assert mean == pytest.approx(158.3333, abs=1e-3)
    assert sd == pytest.approx(
        math.sqrt(((250 - mean) ** 2 + (125 - mean) ** 2 + (100 - mean) ** 2) / 2)
    )
    # t(0.975, 2) = 4.3027
    assert hi - mean == pytest.approx(4.3027 * sd / math.sqrt(3), rel=1e-4)
    assert mean - lo == pytest.approx(hi - mean)


def test_query_fraction_per_block(task_dir):
    table = query_fraction_table(read_curves(task_dir))
    lines = table.splitlines()
    assert lines[0] == "| seed | over the run | 0–1k | 1–2k | 2–3k |"
    assert lines[2] == "| 0 | 50.0 % | 50.0 % | 50.0 % | 50.0 % |"  # every 2nd step
    assert lines[3] == "| 1 | 25.0 % | 25.0 % | 25.0 % | 25.0 % |"
    # mean of 50, 25, 25 = 33.3
    assert lines[-1] == "| mean | 33.3 % | 33.3 % | 33.3 % | 33.3 % |"


def test_paired_tests_use_the_seeds_both_conditions_have(task_dir):
    curves = read_curves(task_dir)
    test = paired_test(curves, "dref", "ef-100", 2500, "cumulative_reward")
    # DREF 250, 125, 100 against EF-100's 50 each: differences 200, 75, 50.
    assert test.seeds == (0, 1, 2)
    assert test.mean_difference == pytest.approx(325 / 3)
    d = [200.0, 75.0, 50.0]
    m = sum(d) / 3
    sd = math.sqrt(sum((x - m) ** 2 for x in d) / 2)
    assert test.t == pytest.approx(m / (sd / math.sqrt(3)))
    assert 0.0 < test.p_t < 0.2
    assert test.p_wilcoxon == pytest.approx(0.25)  # all three positive: exact 2 / 2^3
    assert "paired t(2)" in test.sentence()


def test_authors_figures_and_section(task_dir):
    assert authors_reward("reaching-sim", "dref", 10000) == 390
    assert authors_reward("reaching-sim", "ef-1.6", 5000) == 15  # the paper-rate EF
    assert authors_reward("placing-sim", "ef-8.4", 10000) == 20
    assert authors_reward("lunar-lander", "ef-match", 10000) is None
    assert authors_reward("lunar-lander", "sac", 2500) is None  # not logged
    section = fidelity_section("reaching-sim", task_dir, steps=2500)
    assert "| DREF | 2,500 | 3 | 158.3 ± " in section
    assert "| 18 |" in section  # the authors' DREF at 2.5k
    assert "DREF − EF-match (cumulative_reward, 3 paired seeds)" in section


def test_paired_tests_of_runs_with_no_spread_say_so(tmp_path):
    d = tmp_path / "reaching-sim"
    for seed in range(3):  # DREF = EF-100 on every seed; EF-match 2,500 / 50 = 50 fewer
        _write_run(d, "dref", seed, 25, query_every=1)
        _write_run(d, "ef-100", seed, 25, query_every=1)
        _write_run(d, "ef-match", seed, 50, query_every=1)
    curves = read_curves(d)
    same = paired_test(curves, "dref", "ef-100", 2500, "successes")
    assert same.mean_difference == 0 and not math.isfinite(same.t)
    assert same.sentence().endswith("identical on every seed (difference 0); no test")
    shifted = paired_test(curves, "dref", "ef-match", 2500, "successes").sentence()
    assert shifted.endswith("the same difference, +50.0, on every seed; no test"), shifted

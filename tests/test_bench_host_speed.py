"""bench.report stores the host's speed (a fixed CPU workload) beside every figure it writes."""

from __future__ import annotations

import json

from bench import host_speed, report


def test_measure_times_both_parts():
    m = host_speed.measure(repeats=1)
    assert m["workload_s"] > 0
    assert abs(m["workload_s"] - (m["python_s"] + m["numpy_s"])) < 1e-3
    assert m["load_average_1min"] is None or m["load_average_1min"] >= 0


def test_every_figure_carries_the_host_speed(tmp_path, monkeypatch):
    monkeypatch.setattr(report, "RESULTS", tmp_path / "results.json")
    report.update_results({"browser_wait_p95_s": {"evaluative": 0.25}, "_rows": {"x": ["| a |"]}})
    report.update_results({"browser_wait_p95_s": {"preference": 0.28}, "cold_first_trial_s": 2.5})
    data = json.loads((tmp_path / "results.json").read_text())
    figure = data["browser_wait_p95_s"]
    assert figure["evaluative"] == 0.25 and figure["preference"] == 0.28
    assert figure["host_speed"]["workload_s"] > 0
    assert "host_speed" not in data["_rows"]
    assert data["cold_first_trial_s"] == 2.5  # a plain number stays one
    assert data["host_speed"]["cold_first_trial_s"]["workload_s"] > 0
    assert "browser_wait_p95_s" not in data["host_speed"]  # (it carries its own)

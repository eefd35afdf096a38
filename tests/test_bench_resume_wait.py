"""bench/resume_wait.py's command line and its figures from hand-made runs (no server)."""

from __future__ import annotations

import pytest

from tests.bench_modules import bench_module


def test_the_command_line_defaults_and_limits() -> None:
    bench = bench_module("resume_wait")
    args = bench.parse_args([])
    assert (args.repeat, args.answers, args.only, args.no_write) == (3, 3, None, False)
    args = bench.parse_args(["--repeat", "1", "--only", "answered", "--no-write"])
    assert (args.repeat, args.only, args.no_write) == (1, ["answered"], True)
    with pytest.raises(SystemExit):
        bench.parse_args(["--repeat", "0"])
    with pytest.raises(SystemExit):
        bench.parse_args(["--only", "later"])


def _run(bench, case: str, first: float, new: float | None, seq: int = 3):  # noqa: ANN001, ANN202
    run = bench.Run(case, killed_query=10, killed_seq=seq, max_seq_before=seq)
    run.first = bench.Seen(query_id=10 if case == "shown" else 11, seq=seq, after_s=first)
    if new is not None:
        run.new = bench.Seen(query_id=12, seq=seq + 1, after_s=new)
    run.restart_s, run.load = 1.5, 2.0
    return run


def test_the_headline_is_the_answered_case_slowest_new_query() -> None:
    bench = bench_module("resume_wait")
    runs = {
        "shown": [_run(bench, "shown", 2.0, 9.0)],
        "answered": [_run(bench, "answered", 4.0, 4.0), _run(bench, "answered", 2.5, 2.5)],
    }
    figures = bench.results(runs)
    assert figures["resume_after_kill_s"] == 4.0  # not the shown case's 9.0
    answered = figures["resume_after_kill"]["answered"]
    assert answered["new_query_s"] == {"p50": 3.25, "max": 4.0}
    assert answered["measured"] == 2 and answered["answers_lost"] == 0
    assert "(the one shown at the kill)" in bench.row(
        "shown", figures["resume_after_kill"]["shown"]
    )


def test_a_run_without_a_new_query_leaves_no_headline() -> None:
    bench = bench_module("resume_wait")
    runs = {"answered": [_run(bench, "answered", 4.0, 4.0), _run(bench, "answered", 3.0, None)]}
    assert bench.results(runs)["resume_after_kill_s"] is None
    assert "resume_after_kill_s" not in bench.results({"shown": [_run(bench, "shown", 2.0, 3.0)]})

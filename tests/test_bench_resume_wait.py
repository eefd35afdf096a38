"""bench/resume_wait.py's command line and its figures from hand-made runs (no server)."""

from __future__ import annotations

import pytest

from tests.bench_modules import bench_module


def test_the_command_line_defaults_and_limits() -> None:
    bench = bench_module("resume_wait")
    args = bench.parse_args([])
    assert (args.repeat, args.answers, args.only, args.no_write) == (3, 3, None, False)
    assert args.look_s == [bench.LOOK_S, 0.0]  # a person's look, and the key at once
    args = bench.parse_args(["--repeat", "1", "--only", "answered", "--no-write"])
    assert (args.repeat, args.only, args.no_write) == (1, ["answered"], True)
    with pytest.raises(SystemExit):
        bench.parse_args(["--repeat", "0"])
    with pytest.raises(SystemExit):
        bench.parse_args(["--only", "later"])


def _run(bench, case: str, first: float, new: float | None, seq: int = 3, look: float = 1.5):  # noqa: ANN001, ANN202
    run = bench.Run(case, look_s=look, killed_query=10, killed_seq=seq, max_seq_before=seq)
    run.first = bench.Seen(query_id=10 if case == "shown" else 11, seq=seq, after_s=first)
    if new is not None:
        run.new = bench.Seen(query_id=12, seq=seq + 1, after_s=new)
    run.restart_s, run.load = 1.5, 2.0
    return run


def test_the_headline_is_the_answered_case_slowest_new_query() -> None:
    bench = bench_module("resume_wait")
    shown, answered, at_once = (
        bench.setting("shown", 1.5),
        bench.setting("answered", 1.5),
        bench.setting("answered", 0.0),
    )
    runs = {
        shown: [_run(bench, "shown", 2.0, 9.0)],
        answered: [_run(bench, "answered", 4.0, 4.0), _run(bench, "answered", 2.5, 2.5)],
        at_once: [_run(bench, "answered", 11.0, 11.0, look=0.0)],
    }
    figures = bench.results(runs)
    assert figures["resume_after_kill_s"] == 4.0  # not the shown case's 9.0, nor at once
    assert figures["resume_after_kill_key_at_once_s"] == 11.0
    measured = figures["resume_after_kill"][answered]
    assert measured["new_query_s"] == {"p50": 3.25, "max": 4.0}
    assert measured["measured"] == 2 and measured["answers_lost"] == 0
    line = bench.row(shown, figures["resume_after_kill"][shown])
    assert "(the one shown at the kill)" in line and "| 1.5 | 1 |" in line
    assert "| 0 | 1 |" in bench.row(at_once, figures["resume_after_kill"][at_once])


def test_a_run_without_a_new_query_leaves_no_headline() -> None:
    bench = bench_module("resume_wait")
    answered = bench.setting("answered", 1.5)
    runs = {answered: [_run(bench, "answered", 4.0, 4.0), _run(bench, "answered", 3.0, None)]}
    assert bench.results(runs)["resume_after_kill_s"] is None
    shown = {bench.setting("shown", 1.5): [_run(bench, "shown", 2.0, 3.0)]}
    assert "resume_after_kill_s" not in bench.results(shown)

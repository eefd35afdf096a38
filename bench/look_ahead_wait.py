"""The evaluative look-ahead in Chromium: key -> next clip with it on and off, back to back.

    nice -n 5 .venv/bin/python -m bench.look_ahead_wait              # writes the rows
    nice -n 5 .venv/bin/python -m bench.look_ahead_wait --no-write

One evaluative participant in real Chromium (``bench.browser_wait``'s participant and
server), Reaching-Sim, EF-50 / EF-25 / DREF trials, each setting run with
``DUALGUIDE_LOOK_AHEAD=1`` (the default) and then ``=0`` on a fresh server:

- learners training from their first step (``bench/training_factory.py``: 8 gradient
  steps of batch 512 after every step, as a human-study trial from its 500th step), the
  key pressed 1 s after the clip starts (a person's look): what the look-ahead is for;
- the preset's learners (no training in these short trials), the key pressed the moment
  the clip plays: the hardest case, which leaves the look-ahead no time.

Rows go to BENCHMARKS.md (``evaluative_look_ahead``) and the ratio of the p95s to
``bench/results.json`` (``evaluative_look_ahead_p95_s``).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.browser_wait import cpu_shares, p95, run_setting  # noqa: E402

NOTES = [
    "**Reading the evaluative look-ahead rows** (`bench/look_ahead_wait.py`;"
    " `app/workers/branch_ahead.py`, `learners/evaluative/branching.py`). While the person"
    " watches query t, spare copies of the learner run step t again with each answer (the"
    " most given first; all three with a core to spare) up to their next query, and that"
    " query's clip is drawn; on the answer its branch becomes the learner, with the queries"
    " and networks of the plain learner bit for bit (`tests/learners/test_evaluative_branching.py`,"
    " `tests/app/test_evaluative_look_ahead.py`). Each branch's next query, with its clip,"
    " is left on disk (`app/services/next_query.py`) and stored by the web process in the"
    " answer's own request, so the page does not wait on the worker for it; before the"
    " learner trains too (each answer's next steps are then the same random ones, and"
    " cheap, but the query and its clip are ready). A human-study trial trains after every"
    " step from its 500th (1,250 in all): an answer then waits for the learner's next steps,"
    " about 70 ms each, which is what the look-ahead takes off the wait, given the time a"
    " person looks. A key pressed the moment the clip starts leaves it no time, and the"
    " branches' work costs that answer some milliseconds of a core shared with the"
    " browser. The slowest answers of a trial with the look-ahead are those during which"
    " a spare learner was built (three per trial, each about as long as building the"
    " trial's learner).",
]

SETTINGS = {
    "training, key 1 s into the clip": {"learning_starts": 0, "look_s": 1.0, "steps": 40},
    "not training, key at the clip's start": {"learning_starts": None, "look_s": 0.0, "steps": 30},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args()
    rows = [
        "**Evaluative look-ahead** (`nice -n 5 .venv/bin/python -m bench.look_ahead_wait`: "
        "one participant in Chromium, on and off back to back)",
        "",
        "| setting | look-ahead | answers | key -> next clip p50 (s) | p95 (s) | max (s) "
        "| server CPU per answer (s) | load |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    figures: dict[str, dict[str, float]] = {}
    for name, setting in SETTINGS.items():
        for mode in ("1", "0"):
            os.environ["DUALGUIDE_LOOK_AHEAD"] = mode  # (the server copies the environment)
            ns = argparse.Namespace(
                steps=setting["steps"], queries=6, nice=0, read_s=0.0,
                look_s=setting["look_s"], learning_starts=setting["learning_starts"],
                slots=1, cold=False, wait_ready=False,
            )  # fmt: skip
            waits, load = asyncio.run(run_setting("evaluative", 1, ns))
            a = waits.answers
            cpu = cpu_shares(waits).get("server_cpu_s_per_answer", float("nan"))
            on = "on" if mode == "1" else "off"
            figures.setdefault(name, {})[on] = p95(a)
            rows.append(
                f"| {name} | {on} | {len(a)} | {statistics.median(a):.3f} | **{p95(a):.3f}** "
                f"| {max(a):.3f} | {cpu:.2f} | {load:.1f} |"
            )
            print(rows[-1], flush=True)
    os.environ.pop("DUALGUIDE_LOOK_AHEAD", None)
    print("\n".join(rows))
    if not args.no_write:
        from bench.report import update_results, write_rows

        update_results({"evaluative_look_ahead_p95_s": figures})
        write_rows("evaluative_look_ahead", ["", *rows], notes=NOTES)


if __name__ == "__main__":
    main()

"""Capacity at a human pace: one participant in Chromium and three scripted ones, one server.

    nice -n 5 .venv/bin/python -m bench.capacity                # both guidance types, writes
    nice -n 5 .venv/bin/python -m bench.capacity --only evaluative --no-write

In a real study each participant's browser runs on their own machine, so four Chromium
tabs on the server's two cores measure the tabs, not the server (``bench.browser_wait``'s
four-participant rows stay as a stress row). Here the server (a real ``dualguide serve``
on loopback, the real learners, Reaching-Sim, the demo's budgets) runs one study with four
participants at once:

- one in Debian's Chromium (Playwright), as in ``bench.browser_wait``, pressing each key
  0.3 s after the query's clip(s) have played through; its key -> next clip playing is
  the figure (``capacity_p95_s``);
- three scripted over HTTP the way the page behaves: the state from the push stream
  (``/api/events``), each clip's bytes fetched, the answer sent when the clip has played
  through (its length read from the file with PyAV) plus 0.3 s, the next trial and the
  survey as the page does. Their wait, from the answer's reply to the next query's clips
  received, is printed beside it (they do not decode or draw).

Figures go to ``bench/results.json`` (``capacity_p95_s`` per guidance type) and a table in
BENCHMARKS.md, with the load average and the machine's CPU split while it ran.
"""

from __future__ import annotations

import argparse
import asyncio
import io
import os
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.api_load import (  # noqa: E402
    Load,
    _call,
    act_between_queries,
    latest_state,
    stop_stream,
)
from bench.browser_wait import (  # noqa: E402
    CHROMIUM,
    CHROMIUM_ARGS,
    Waits,
    cpu_cell,
    p95,
    participant,
    pooled,
    trace_table,
    wait_ready,
)
from bench.http11 import Connection, event_stream  # noqa: E402
from bench.loopback import LoopbackServer, make_study  # noqa: E402
from bench.proc_cpu import Split  # noqa: E402

AFTER_S = 0.3  # a person presses the key this long after the clip has played through


def clip_seconds(mp4: bytes) -> float:
    """How long an H.264 clip plays (frames / frame rate), read with PyAV."""
    import av

    with av.open(io.BytesIO(mp4)) as container:
        stream = container.streams.video[0]
        frames = stream.frames or sum(1 for _ in container.demux(stream) if _.size)
        rate = float(stream.average_rate or stream.guessed_rate or 5)
    return frames / rate if rate else 0.0


async def scripted(token: str, where: tuple[str, int], load: Load, waits: list[float]) -> None:
    """One participant's page, scripted: push stream, clips fetched, answers at a human pace."""
    api = f"/p/{token}/api"
    http = Connection(*where)
    states: asyncio.Queue = asyncio.Queue()
    reader = asyncio.create_task(event_stream(*where, f"{api}/events", states))
    rng = random.Random(token)
    answered: set[int] = set()
    replied_at: float | None = None
    try:
        while True:
            _, state, _ = await latest_state(states, timeout=600)
            phase, query = state["phase"], state.get("query")
            if phase == "trial" and query and query["id"] not in answered:
                seconds = 0.0
                for clip in query["clips"]:
                    res = await _call(http, load, "clip", "GET", clip)
                    if res is not None and res.status_code == 200:
                        seconds = max(seconds, clip_seconds(res.content))
                if replied_at is not None:  # answer's reply -> this query's clips received
                    waits.append(time.monotonic() - replied_at)
                await asyncio.sleep(seconds + AFTER_S)
                body = {"query_id": query["id"], "key": rng.choice(query["keys"])}
                res = await _call(http, load, "answer", "POST", f"{api}/answer", json_body=body)
                answered.add(query["id"])
                replied_at = (
                    time.monotonic() if res is not None and res.status_code == 200 else None
                )
                continue
            if phase == "trial_done":
                replied_at = None  # a trial's last answer leads to no next query
            if await act_between_queries(http, load, api, state, rng):
                return
    finally:
        await stop_stream(reader)
        http.close()


async def run(guidance: str, args: argparse.Namespace) -> tuple[Waits, list[float], Load, float]:
    """One server, one Chromium and three scripted participants of one study."""
    from playwright.async_api import async_playwright

    with tempfile.TemporaryDirectory(prefix="dg-capacity-") as tmp:
        data = Path(tmp) / "data"
        budget = args.steps if guidance == "evaluative" else args.queries
        tokens = make_study(
            data, f"capacity {guidance}", guidance=guidance, budget=budget, participants=4
        )
        env = {"DUALGUIDE_MAX_CONCURRENT_LEARNERS": "4"}
        server = LoopbackServer(data, learner_factory="", env=env, nice=args.nice)
        server.start()
        wait_ready(server.url)
        host, port = server.url.removeprefix("http://").split(":")
        waits, scripted_waits, load = Waits(), [], Load()
        try:
            async with async_playwright() as p:
                browser = await p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
                split = Split(server.process.pid)
                split.start()
                await asyncio.gather(
                    participant(
                        browser,
                        server.url,
                        tokens[0],
                        guidance,
                        waits,
                        look_through=AFTER_S,
                        trace=args.trace_lines,
                    ),
                    *(scripted(t, (host, int(port)), load, scripted_waits) for t in tokens[1:]),
                )
                waits.cpu = split.stop()
                await browser.close()
            average = os.getloadavg()[0]
        finally:
            server.stop()
    return waits, scripted_waits, load, average


def main() -> None:
    """Run both guidance types, print the table, store the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", action="append", choices=["evaluative", "preference"])
    parser.add_argument("--steps", type=int, default=30, help="evaluative trial budget")
    parser.add_argument("--queries", type=int, default=6, help="preference trial budget")
    parser.add_argument("--nice", type=int, default=0, help="niceness of the server")
    parser.add_argument("--no-write", action="store_true", help="print only")
    parser.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="run each guidance type this many times (a fresh server each) and pool the "
        "answers: one run's p95 of 15 preference answers is their largest",
    )
    parser.add_argument(
        "--trace",
        action="store_true",
        help="also print, per Chromium answer, when its answer was stored, the next query "
        "pushed and its clip loaded and playing (bench.browser_wait's trace)",
    )
    args = parser.parse_args()
    args.trace_lines = [] if args.trace else None
    header = [
        "| guidance | Chromium answers | key -> next clip p50 (s) | p95 (s) | max (s) "
        "| scripted answers | answer -> next clips received p50 / p95 (s) | errors | load "
        "| CPU while they ran (per answer: all four participants' answers) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    rows, results = [], {"capacity_p95_s": {}}
    for guidance in args.only or ["evaluative", "preference"]:
        runs = [asyncio.run(run(guidance, args)) for _ in range(max(1, args.repeat))]
        waits = pooled([w for w, _, _, _ in runs])
        others = [x for _, o, _, _ in runs for x in o]
        errors = [e for _, _, lo, _ in runs for e in lo.errors]
        average = max(avg for _, _, _, avg in runs)
        a = waits.answers
        results["capacity_p95_s"][guidance] = p95(a) if a else None
        scripted_cell = f"{statistics.median(others):.3f} / {p95(others):.3f}" if others else "-"
        rows.append(
            f"| {guidance} | {len(a)} | {statistics.median(a):.3f} | {p95(a):.3f} | "
            f"{max(a):.3f} | {len(others)} | {scripted_cell} | {len(errors)} | "
            f"{average:.1f} | {cpu_cell(Waits(answers=a + others, cpu=waits.cpu))} |"
        )
        print(rows[-1], flush=True)
        if errors:
            print("  errors:", errors[:5], flush=True)
    print("\n".join(header + rows))
    if args.trace_lines:
        print("\n".join(trace_table(args.trace_lines)))
    print(results)
    if not args.no_write:
        from bench.report import update_results, write_rows

        update_results(results)
        command = "nice -n 5 .venv/bin/python -m bench.capacity"
        if args.repeat > 1:
            command += f" --repeat {args.repeat}"
        write_rows("capacity", [f"\n**Capacity at a human pace** (`{command}`)\n", *header, *rows])


if __name__ == "__main__":
    main()

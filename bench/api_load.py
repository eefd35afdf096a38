"""API load: 50 concurrent scripted participants for 60 s against one server on loopback.

    nice -n 5 .venv/bin/python bench/api_load.py [--participants 50] [--seconds 60]

A real ``dualguide serve`` on 127.0.0.1 (its own data folder, SQLite WAL) with the
test-only scripted learners (``tests/app/scripted_learners.py``: they ask through the real
web teacher from real worker processes, without training a network, so the load is the
server's, not SAC's). 50 participants each run the page's loop in an asyncio task of
one httpx ``AsyncClient``: poll ``/p/<token>/api/state`` every 0.5 s as the page does,
fetch each query's clip, answer it, go to the next trial and fill in the survey at the
end. It stops by itself after ``--seconds``. Figures: requests/s, latency p50/p99 of every
request, and errors (transport errors, timeouts and any 5xx; 4xx answers the protocol
expects — 409 when a query closed before the answer — are counted apart).
"""

from __future__ import annotations

import argparse
import asyncio
import random
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.loopback import LoopbackServer, make_study  # noqa: E402

POLL_S = 0.5  # the participant page polls its state about this often

#: What the latest row's code changed, and the figure the same bench gave before that change
#: on the same machine the same night (``--no-write``, other helpers' jobs running alike).
NOTES = [
    "API load, what changed for the `api_load` row (issue 7): the state poll "
    "`GET /p/<token>/api/state` (93% of the requests) is answered on the event loop by "
    "`app.services.poll.read_state` - two pre-built SQL Core statements (participant + study "
    "+ trials; counts, latest clip and the pending query's row) on a one-connection engine - "
    "instead of ORM loads with lazy relationships in a sync route (3 thread-pool hops); its "
    "rare writes (shown_at, a paused trial queued) run in a thread. The four actions (start, "
    "answer, next, survey) run their session in one thread-pool call, at most 4 threads, their "
    "writes queued on a lock and committed at once (no SQLite busy-retry sleeps). Same answers: "
    "`tests/app/test_app_poll.py` compares the fast and the ORM state in every phase. "
    "Before this change, same command with `--no-write`, same machine, 2026-12-13 00:13 UTC: "
    "90 req/s (5471 requests, 138 answers), p50 27.3 ms, **p99 733.6 ms**, 0 errors (state poll "
    "p99 711.8 ms, start p99 1340.6 ms); one state poll in-process p50 3.4 ms, p99 7.7 ms. "
    "The remaining tail is the burst of 50 starts in the first second and moments when the "
    "shared 2 cores were busy with other helpers' training (two processes at ~75% each).",
]


@dataclass
class Load:
    """Every request's latency, status counts and errors."""

    latencies: list[float] = field(default_factory=list)
    by_endpoint: dict[str, list[float]] = field(default_factory=dict)
    statuses: Counter = field(default_factory=Counter)
    errors: list[str] = field(default_factory=list)
    answers: int = 0
    finished: int = 0


async def _call(http: httpx.AsyncClient, load: Load, name: str, method: str, url: str, **kw):  # noqa: ANN003, ANN202
    began = time.perf_counter()
    try:
        res = await http.request(method, url, **kw)
    except httpx.HTTPError as exc:
        load.errors.append(f"{name}: {exc!r}")
        return None
    took = time.perf_counter() - began
    load.latencies.append(took)
    load.by_endpoint.setdefault(name, []).append(took)
    load.statuses[res.status_code] += 1
    if res.status_code >= 500:
        load.errors.append(f"{name}: {res.status_code} {res.text[:200]}")
    return res


async def participant(
    http: httpx.AsyncClient, token: str, load: Load, stop_at: float, rng: random.Random
) -> None:
    """The page's loop for one participant until ``stop_at``."""
    api = f"/p/{token}/api"
    await asyncio.sleep(rng.uniform(0, POLL_S))
    answered: set[int] = set()
    while time.monotonic() < stop_at:
        res = await _call(http, load, "state", "GET", f"{api}/state")
        if res is None or res.status_code != 200:
            await asyncio.sleep(POLL_S)
            continue
        state = res.json()
        phase = state["phase"]
        if phase == "instructions":
            await _call(http, load, "start", "POST", f"{api}/start")
        elif phase == "trial" and state["query"] and state["query"]["id"] not in answered:
            query = state["query"]
            for clip in query["clips"]:
                await _call(http, load, "clip", "GET", clip)
            await asyncio.sleep(rng.uniform(0.2, 1.0))  # looks at the clip, presses a key
            key = rng.choice(query["keys"])
            body = {"query_id": query["id"], "key": key}
            res = await _call(http, load, "answer", "POST", f"{api}/answer", json=body)
            if res is not None and res.status_code == 200:
                answered.add(query["id"])
                load.answers += 1
            continue
        elif phase == "trial_done":
            await _call(http, load, "next", "POST", f"{api}/next")
            continue
        elif phase == "survey":
            ratings = [
                {"trial": t, "question": q, "value": rng.randint(1, 5)}
                for t in range(1, state["n_trials"] + 1)
                for q in ("E", "I", "C")
            ]
            body = {"ratings": ratings, "comment": "load"}
            await _call(http, load, "survey", "POST", f"{api}/survey", json=body)
            continue
        elif phase == "done":
            load.finished += 1
            return
        await asyncio.sleep(POLL_S)


async def drive(url: str, tokens: list[str], seconds: float) -> tuple[Load, float]:
    """All participants at once for ``seconds``; (figures, wall seconds)."""
    load = Load()
    limits = httpx.Limits(max_connections=len(tokens) + 10, max_keepalive_connections=len(tokens))
    async with httpx.AsyncClient(base_url=url, timeout=10.0, limits=limits) as http:
        began = time.monotonic()
        stop_at = began + seconds
        rngs = [random.Random(i) for i in range(len(tokens))]
        await asyncio.gather(
            *(participant(http, t, load, stop_at, r) for t, r in zip(tokens, rngs, strict=True))
        )
        return load, time.monotonic() - began


def percentile(values: list[float], q: float) -> float:
    """The q-quantile (0..1) by linear interpolation."""
    if not values:
        return float("nan")
    ordered = sorted(values)
    pos = q * (len(ordered) - 1)
    lo, hi = int(pos), min(int(pos) + 1, len(ordered) - 1)
    return ordered[lo] + (ordered[hi] - ordered[lo]) * (pos - lo)


def inprocess_state_ms(calls: int = 300) -> tuple[float, float]:
    """The server's own cost of one state poll: (p50, p99) ms, sequential, in-process (ASGI).

    No network, no concurrency, no other client: what one ``/p/<token>/api/state`` costs
    the server, to read the loopback figures against (requests/s a core could serve).
    """
    from starlette.testclient import TestClient

    from bench.fuzz import make_app, seed

    with tempfile.TemporaryDirectory(prefix="dualguide-state-") as tmp:
        seeded = seed(Path(tmp) / "data")
        token = seeded.tokens[0]
        with TestClient(make_app(seeded.data_dir)) as client:
            times = []
            for _ in range(calls):
                began = time.perf_counter()
                res = client.get(f"/p/{token}/api/state")
                times.append(time.perf_counter() - began)
                res.raise_for_status()
    return percentile(times, 0.5) * 1000, percentile(times, 0.99) * 1000


def main(argv: list[str] | None = None) -> int:
    """Run the load, print and record the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--learners", type=int, default=4, help="max concurrent learners")
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="dualguide-load-") as tmp:
        data = Path(tmp) / "data"
        tokens = make_study(
            data, "load", guidance="evaluative", budget=40, participants=args.participants
        )
        env = {"DUALGUIDE_MAX_CONCURRENT_LEARNERS": str(args.learners)}
        server = LoopbackServer(data, env=env)
        server.start()
        try:
            load, wall = asyncio.run(drive(server.url, tokens, args.seconds))
        finally:
            server.stop()
    own50, own99 = inprocess_state_ms()
    print(f"one state poll in-process (no load): p50 {own50:.1f} ms, p99 {own99:.1f} ms")
    n = len(load.latencies)
    p50, p99 = percentile(load.latencies, 0.5) * 1000, percentile(load.latencies, 0.99) * 1000
    rps = n / wall
    errors = len(load.errors)
    print(
        f"{args.participants} participants, {wall:.0f} s: {n} requests, {rps:.1f} req/s, "
        f"p50 {p50:.1f} ms, p99 {p99:.1f} ms, errors {errors}, answers {load.answers}, "
        f"statuses {dict(sorted(load.statuses.items()))}"
    )
    for name, values in sorted(load.by_endpoint.items()):
        print(
            f"  {name:7s} n={len(values):5d}  p50 {percentile(values, 0.5) * 1000:6.1f} ms  "
            f"p99 {percentile(values, 0.99) * 1000:6.1f} ms"
        )
    for line in load.errors[:10]:
        print("  error:", line)
    if args.no_write:
        return 0
    from bench.report import machine, update_results, write_rows

    update_results(
        {
            "api_p99_ms": round(p99, 1),
            "api_p50_ms": round(p50, 1),
            "api_errors": errors,
            "api_requests_per_s": round(rps, 1),
            "api_participants": args.participants,
            "api_state_inprocess_ms": {"p50": round(own50, 2), "p99": round(own99, 2)},
        }
    )
    ok = errors == 0 and p99 <= 100
    write_rows(
        "api_load",
        [
            f"| API load: {args.participants} concurrent scripted participants, "
            f"{args.seconds:.0f} s (page loop: state poll every {POLL_S} s, clip, answer, "
            f"next, survey; scripted learners, {args.learners} workers) | req/s, latency, "
            f"errors | {rps:.0f} req/s ({n} requests, {load.answers} answers), p50 "
            f"{p50:.1f} ms, **p99 {p99:.1f} ms**, **{errors} errors**; one state poll in-process "
            f"without load: p50 {own50:.1f} ms, p99 {own99:.1f} ms | 0 errors, p99 <= 100 ms "
            f"| {'meets' if ok else 'misses'} | `nice -n 5 .venv/bin/python bench/api_load.py` "
            f"| {machine()} |"
        ],
        notes=NOTES,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""API load: 50 concurrent scripted participants for 60 s against one server on loopback.

    nice -n 5 .venv/bin/python bench/api_load.py [--participants 50] [--seconds 60]
        [--database sqlite|postgresql]
    nice -n 5 .venv/bin/python bench/api_load.py --push    # the page with push, no polls

``--database postgresql`` runs the same load on a throwaway PostgreSQL cluster on loopback
(``tests/pg.py``: Debian's postgresql, fsync off as in the tests) instead of SQLite.

A real ``dualguide serve`` on 127.0.0.1 (its own data folder, SQLite WAL) with the
test-only scripted learners (``tests/app/scripted_learners.py``: they ask through the real
web teacher from real worker processes, without training a network, so the load is the
server's, not SAC's). 50 participants each run the page's loop in an asyncio task of
one client: poll ``/p/<token>/api/state`` every 0.5 s as the page does (after an answer,
every 0.1 s up to 15 times until the next query shows, as the page does), fetch each
query's clip, answer it, go to the next trial and fill in the survey at the end. It stops
by itself after ``--seconds``. Figures: requests/s, latency p50/p99 of every request, and
errors (transport errors, timeouts and any 5xx; 4xx answers the protocol
expects — 409 when a query closed before the answer — are counted apart).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import random
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.http11 import Connection, HTTPFailure, event_stream  # noqa: E402
from bench.loopback import LoopbackServer, make_study  # noqa: E402
from bench.quantiles import percentile  # noqa: E402

POLL_S = 0.5  # the participant page polls its state about this often
# after an answer the page reads again every 0.1 s, up to 15 times, until the next query
# shows (static/participant.js, so a query prepared ahead is seen at once)
FAST_S, FAST_READS = 0.1, 15


@dataclass
class Load:
    """Every request's latency, status counts and errors."""

    latencies: list[float] = field(default_factory=list)
    by_endpoint: dict[str, list[float]] = field(default_factory=dict)
    timeline: list[tuple[float, str, float]] = field(default_factory=list)  # (wall, name, s)
    statuses: Counter = field(default_factory=Counter)
    errors: list[str] = field(default_factory=list)
    answers: int = 0
    finished: int = 0
    not_modified: int = 0
    client_lags: list[tuple[float, float]] = field(default_factory=list)  # (wall, ms)
    #: --push: from an answer's reply to the event that shows the next query (s)
    push_gaps: list[float] = field(default_factory=list)
    events: int = 0


async def watch_client_lag(load: Load, stop_at: float) -> None:
    """Record when this client's own event loop woke > 5 ms late from a 10 ms sleep.

    Such a lag is counted in every request in flight then (the response waited for the
    client, not the server), so the diagnosis shows it next to the server's own lags.
    """
    while time.monotonic() < stop_at:
        began = time.perf_counter()
        await asyncio.sleep(0.010)
        late = (time.perf_counter() - began - 0.010) * 1000
        if late > 5.0:
            load.client_lags.append((time.time(), late))


class HttpxClient:
    """The ``--client httpx`` variant: every participant on one shared httpx AsyncClient."""

    def __init__(self, http: Any) -> None:
        self.http = http

    async def request(self, method: str, path: str, json_body: Any = None, headers=None):  # noqa: ANN001, ANN201
        import httpx

        try:
            return await self.http.request(method, path, json=json_body, headers=headers)
        except httpx.HTTPError as exc:
            raise HTTPFailure(f"{method} {path}: {exc!r}") from exc


async def _call(http: Any, load: Load, name: str, method: str, url: str, **kw):  # noqa: ANN003, ANN202
    wall, began = time.time(), time.perf_counter()
    try:
        res = await http.request(method, url, **kw)
    except HTTPFailure as exc:
        load.errors.append(f"{name}: {exc}")
        return None
    took = time.perf_counter() - began
    load.timeline.append((wall, name, took))
    load.latencies.append(took)
    load.by_endpoint.setdefault(name, []).append(took)
    load.statuses[res.status_code] += 1
    if res.status_code >= 500:
        load.errors.append(f"{name}: {res.status_code} {res.text[:200]}")
    return res


def _survey_body(rng: random.Random, n_trials: int) -> dict:
    """A survey answer: a random 1..5 rating of every trial on every question."""
    ratings = [
        {"trial": t, "question": q, "value": rng.randint(1, 5)}
        for t in range(1, n_trials + 1)
        for q in ("E", "I", "C")
    ]
    return {"ratings": ratings, "comment": "load"}


async def act_between_queries(
    http: Any, load: Load, api: str, state: dict[str, Any], rng: random.Random
) -> bool:
    """What the page does on a state that asks for no answer: start, next trial, survey.

    True once the participant is done; a trial state (waiting for its query, or for one
    already answered) asks for nothing.
    """
    phase = state["phase"]
    if phase == "instructions":
        await _call(http, load, "start", "POST", f"{api}/start")
    elif phase == "trial_done":
        await _call(http, load, "next", "POST", f"{api}/next")
    elif phase == "survey":
        body = _survey_body(rng, state["n_trials"])
        await _call(http, load, "survey", "POST", f"{api}/survey", json_body=body)
    elif phase == "done":
        load.finished += 1
        return True
    return False


async def latest_state(states: asyncio.Queue, timeout: float) -> tuple[float, dict, int]:
    """The newest state an ``event_stream`` has queued, waiting up to ``timeout`` s for
    one (``TimeoutError`` after): (its arrival time, the state, how many states were taken).
    The ones before it are dropped: the page, too, draws only the latest."""
    arrived, state = await asyncio.wait_for(states.get(), timeout=timeout)
    taken = 1
    while not states.empty():
        arrived, state = states.get_nowait()
        taken += 1
    return arrived, state, taken


async def stop_stream(reader: asyncio.Task) -> None:
    """Cancel an ``event_stream`` task and wait for it to end (its errors are the caller's)."""
    reader.cancel()
    with contextlib.suppress(asyncio.CancelledError, Exception):
        await reader


async def participant(
    http: Any, token: str, load: Load, stop_at: float, rng: random.Random, etag: bool = True
) -> None:
    """The page's loop for one participant until ``stop_at``.

    etag: send the last state's ETag back (``If-None-Match``) as the page does; a 304
    means the state is the one already read.
    """
    api = f"/p/{token}/api"
    await asyncio.sleep(rng.uniform(0, POLL_S))
    answered: set[int] = set()
    state: dict[str, Any] | None = None
    tag = ""
    fast = 0  # reads left at FAST_S after an answer (the page's catch-up reads)
    while time.monotonic() < stop_at:
        headers = {"If-None-Match": tag} if etag and tag and state is not None else None
        res = await _call(http, load, "state", "GET", f"{api}/state", headers=headers)
        if res is not None and res.status_code == 304 and state is not None:
            load.not_modified += 1
        elif res is None or res.status_code != 200:
            await asyncio.sleep(POLL_S)
            continue
        else:
            state = res.json()
            tag = res.headers.get("etag", "")
        phase = state["phase"]
        if phase == "instructions":
            await _call(http, load, "start", "POST", f"{api}/start")
        elif phase == "trial" and state["query"] and state["query"]["id"] not in answered:
            query = state["query"]
            fast = 0
            for clip in query["clips"]:
                await _call(http, load, "clip", "GET", clip)
            await asyncio.sleep(rng.uniform(0.2, 1.0))  # looks at the clip, presses a key
            key = rng.choice(query["keys"])
            body = {"query_id": query["id"], "key": key}
            res = await _call(http, load, "answer", "POST", f"{api}/answer", json_body=body)
            if res is not None and res.status_code == 200:
                answered.add(query["id"])
                load.answers += 1
                fast = FAST_READS
            continue
        elif phase == "trial_done":
            await _call(http, load, "next", "POST", f"{api}/next")
            continue
        elif phase == "survey":
            body = _survey_body(rng, state["n_trials"])
            await _call(http, load, "survey", "POST", f"{api}/survey", json_body=body)
            continue
        elif phase == "done":
            load.finished += 1
            return
        if fast > 0:
            fast -= 1
            await asyncio.sleep(FAST_S)
        else:
            await asyncio.sleep(POLL_S)


async def push_participant(
    http: Any, token: str, load: Load, stop_at: float, rng: random.Random, where: tuple
) -> None:
    """The page's loop with push (``--push``): the state comes by server-sent events.

    One stream per participant (``/api/events``, a connection of its own, as the page's
    ``EventSource``), actions on the participant's keep-alive connection; no state polls
    (the page's 5 s safety-net poll is left out: it is one request per 5 s).
    """
    api = f"/p/{token}/api"
    await asyncio.sleep(rng.uniform(0, POLL_S))
    states: asyncio.Queue = asyncio.Queue()
    reader = asyncio.create_task(event_stream(*where, f"{api}/events", states))
    answered: set[int] = set()
    answered_at: float | None = None
    try:
        while time.monotonic() < stop_at:
            try:
                left = max(0.01, stop_at - time.monotonic())
                arrived, state, taken = await latest_state(states, timeout=left)
            except TimeoutError:
                break
            load.events += taken
            phase, query = state["phase"], state.get("query")
            if phase == "trial" and query and query["id"] not in answered:
                if answered_at is not None:
                    load.push_gaps.append(arrived - answered_at)
                    answered_at = None
                for clip in query["clips"]:
                    await _call(http, load, "clip", "GET", clip)
                await asyncio.sleep(rng.uniform(0.2, 1.0))  # looks at the clip, presses a key
                body = {"query_id": query["id"], "key": rng.choice(query["keys"])}
                res = await _call(http, load, "answer", "POST", f"{api}/answer", json_body=body)
                if res is not None and res.status_code == 200:
                    answered.add(query["id"])
                    load.answers += 1
                    answered_at = time.monotonic()
                continue
            if phase == "trial_done":
                answered_at = None  # a trial's last answer leads to no next query
            if await act_between_queries(http, load, api, state, rng):
                return
    finally:
        await stop_stream(reader)
        if reader.done() and not reader.cancelled() and reader.exception() is not None:
            load.errors.append(f"events: {reader.exception()!r}")


async def drive(
    url: str,
    tokens: list[str],
    seconds: float,
    client: str = "http11",
    etag: bool = True,
    push: bool = False,
) -> tuple[Load, float]:
    """All participants at once for ``seconds``; (figures, wall seconds).

    client: ``http11`` (``bench.http11``: one keep-alive connection per participant, as a
    browser tab) or ``httpx`` (one shared ``httpx.AsyncClient``, the bench's first client).
    """
    load = Load()
    host, port = url.removeprefix("http://").split(":")
    rngs = [random.Random(i) for i in range(len(tokens))]

    async def run(clients: list[Any]) -> tuple[Load, float]:
        began = time.monotonic()
        stop_at = began + seconds
        await asyncio.gather(
            watch_client_lag(load, stop_at),
            *(
                push_participant(c, t, load, stop_at, r, (host, int(port)))
                if push
                else participant(c, t, load, stop_at, r, etag)
                for c, t, r in zip(clients, tokens, rngs, strict=True)
            ),
        )
        return load, time.monotonic() - began

    if client == "httpx":
        import httpx

        n = len(tokens)
        limits = httpx.Limits(max_connections=n + 10, max_keepalive_connections=n)
        async with httpx.AsyncClient(base_url=url, timeout=10.0, limits=limits) as http:
            return await run([HttpxClient(http)] * n)
    connections = [Connection(host, int(port)) for _ in tokens]
    try:
        return await run(connections)
    finally:
        for conn in connections:
            conn.close()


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


def tree_cpu_s(pid: int) -> dict[str, float]:
    """CPU seconds (user + system, with reaped children's) of ``pid`` and of its live
    descendants, by kind: ``server`` (pid itself) and ``workers`` (everything below it:
    fork server, trial workers)."""
    tick = os.sysconf("SC_CLK_TCK")
    stats: dict[int, tuple[int, float]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        cpu = sum(int(f) for f in fields[11:15]) / tick  # utime stime cutime cstime
        stats[int(entry.name)] = (int(fields[1]), cpu)
    below, todo = set(), [pid]
    while todo:
        parent = todo.pop()
        kids = [p for p, (pp, _) in stats.items() if pp == parent and p not in below]
        below.update(kids)
        todo += kids
    return {
        "server": stats.get(pid, (0, 0.0))[1],
        "workers": sum(stats[p][1] for p in below),
    }


def _endpoint(path: str) -> str:
    """The bench's name for a server path (``/p/<t>/api/state`` -> state, clips -> clip)."""
    if "/clips/" in path:
        return "clip"
    return path.rsplit("/", 1)[-1]


def diagnose(load: Load, timing_log: Path, first_s: float = 2.0) -> None:
    """Print where the latency tail is: by endpoint, over time, and app time vs client time.

    timing_log: the server's ``DUALGUIDE_TIMING_LOG`` (``app.core.timing``): each request's
    time inside the app and the event loop's lags. A slow request whose app time is small
    waited outside the route (the loop busy with something else, or no core for the process).
    """
    if not load.timeline:
        return
    t0 = min(w for w, _, _ in load.timeline)
    server: list[tuple[float, float, str]] = []
    lags: list[tuple[float, float]] = []
    for line in timing_log.read_text().splitlines():
        parts = line.split()
        if parts and parts[0] == "req":
            server.append((float(parts[1]), float(parts[2]), _endpoint(parts[4])))
        elif parts and parts[0] == "lag":
            lags.append((float(parts[1]), float(parts[2])))
    early = [t for w, _, t in load.timeline if w - t0 < first_s]
    late = [t for w, _, t in load.timeline if w - t0 >= first_s]
    print(f"diagnosis (times from the first request; app time from {timing_log.name}):")
    for label, values in ((f"first {first_s:.0f} s", early), ("the rest", late)):
        print(
            f"  {label:9s} n={len(values):5d}  p50 {percentile(values, 0.5) * 1000:6.1f} ms  "
            f"p99 {percentile(values, 0.99) * 1000:6.1f} ms  max {max(values or [0]) * 1000:6.1f} ms"
        )
    for name, values in sorted(load.by_endpoint.items()):
        print(f"  {name:7s} max {max(values) * 1000:6.1f} ms")
    bins: dict[int, list[float]] = {}
    for w, _, t in load.timeline:
        bins.setdefault(int((w - t0) // 5), []).append(t)
    print(
        "  p99 per 5 s: "
        + " ".join(f"{percentile(v, 0.99) * 1000:.0f}" for _, v in sorted(bins.items()))
    )
    rel = [(w - t0, ms) for w, ms in lags]
    print(
        f"  event-loop lags > 5 ms: {len(rel)} (first {first_s:.0f} s: "
        f"{sum(1 for t, _ in rel if t < first_s)}), > 50 ms: {sum(1 for _, ms in rel if ms > 50)}, "
        f"max {max((ms for _, ms in rel), default=0):.0f} ms"
    )
    srv_by = {}
    for name in {n for _, _, n in server}:
        srv_by[name] = [ms for _, ms, n in server if n == name]
    for name, values in sorted(srv_by.items()):
        print(
            f"  in the app: {name:7s} n={len(values):5d} p50 {percentile(values, 0.5):6.1f} ms "
            f"p99 {percentile(values, 0.99):6.1f} ms max {max(values):6.1f} ms"
        )
    crel = [(w - t0, ms) for w, ms in load.client_lags]
    print(
        f"  client loop lags > 5 ms: {len(crel)}, > 50 ms: {sum(1 for _, ms in crel if ms > 50)}, "
        f"max {max((ms for _, ms in crel), default=0):.0f} ms, total {sum(ms for _, ms in crel):.0f} ms"
    )
    print(
        "  slowest requests: at s, endpoint, client ms, app ms, server / client loop lag ms in it"
    )
    for w, name, took in sorted(load.timeline, key=lambda r: -r[2])[:15]:
        inside = [ms for sw, ms, n in server if n == name and w - 0.002 <= sw <= w + took]
        app_ms = min(inside) if inside else float("nan")
        lag = sum(ms for lw, ms in lags if w <= lw <= w + took + 0.01)
        clag = sum(ms for lw, ms in load.client_lags if w <= lw <= w + took + 0.01)
        print(
            f"    {w - t0:6.2f}  {name:7s} {took * 1000:7.1f} {app_ms:7.1f} {lag:7.1f} {clag:7.1f}"
        )


def main(argv: list[str] | None = None) -> int:
    """Run the load, print and record the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--learners", type=int, default=4, help="max concurrent learners")
    parser.add_argument("--no-write", action="store_true")
    parser.add_argument(
        "--client",
        choices=("http11", "httpx"),
        default="http11",
        help="the participants' HTTP client (httpx: the bench's first, CPU-heavy client)",
    )
    parser.add_argument(
        "--no-etag", action="store_true", help="poll without If-None-Match (the page before 304s)"
    )
    parser.add_argument(
        "--push",
        action="store_true",
        help="the page with push: state by server-sent events (/api/events), no polling",
    )
    parser.add_argument(
        "--diagnose",
        action="store_true",
        help="log the server's own request times and loop lags and print where the tail is",
    )
    parser.add_argument(
        "--database",
        choices=("sqlite", "postgresql"),
        default="sqlite",
        help="the server's database (postgresql: a throwaway cluster on loopback)",
    )
    args = parser.parse_args(argv)
    cluster = None
    if args.database == "postgresql":
        from tests.pg import PgCluster

        cluster = PgCluster().start()
        os.environ["DUALGUIDE_DATABASE_URL"] = cluster.create_database("load")
    try:
        return _run(args)
    finally:
        if cluster is not None:
            os.environ.pop("DUALGUIDE_DATABASE_URL", None)
            cluster.stop()


def _run(args: argparse.Namespace) -> int:
    """The load on the chosen database, its figures printed and recorded."""
    with tempfile.TemporaryDirectory(prefix="dualguide-load-") as tmp:
        data = Path(tmp) / "data"
        tokens = make_study(
            data, "load", guidance="evaluative", budget=40, participants=args.participants
        )
        env = {"DUALGUIDE_MAX_CONCURRENT_LEARNERS": str(args.learners)}
        timing_log = Path(tmp) / "timing.log"
        if args.diagnose:
            env["DUALGUIDE_TIMING_LOG"] = str(timing_log)
        server = LoopbackServer(data, env=env)
        server.start()
        pid = server.process.pid if server.process is not None else 0
        cpu0, own0 = tree_cpu_s(pid), time.process_time()
        try:
            load, wall = asyncio.run(
                drive(server.url, tokens, args.seconds, args.client, not args.no_etag, args.push)
            )
            cpu1, own1 = tree_cpu_s(pid), time.process_time()
        finally:
            server.stop()
        if args.diagnose:
            diagnose(load, timing_log)
            print(
                f"  CPU during the load (s, of {wall:.0f} s wall): client {own1 - own0:.1f}, "
                f"server {cpu1['server'] - cpu0['server']:.1f}, "
                f"fork server + workers {cpu1['workers'] - cpu0['workers']:.1f}"
            )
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
    if args.push:
        gaps = load.push_gaps
        print(
            f"push: {load.events} state events; answer -> next query's event: n={len(gaps)} "
            f"p50 {percentile(gaps, 0.5) * 1000:.1f} ms, p99 {percentile(gaps, 0.99) * 1000:.1f} ms"
        )
    lags = [ms for _, ms in load.client_lags]
    print(
        f"client {args.client}, etag {not args.no_etag}: its own loop lags > 5 ms: {len(lags)}, "
        f"max {max(lags, default=0):.0f} ms; load average {os.getloadavg()[0]:.2f}"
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

    if args.database == "postgresql":
        return _record_postgresql(args, rps, n, load, p50, p99, errors, own50, own99)
    if args.push:  # beside the polling figures, not instead of them
        update_results(
            {
                "api_push": {
                    "p99_ms": round(p99, 1),
                    "p50_ms": round(p50, 1),
                    "errors": errors,
                    "requests_per_s": round(rps, 1),
                    "participants": args.participants,
                    "answer_to_next_query_event_p50_ms": round(
                        percentile(load.push_gaps, 0.5) * 1000, 1
                    ),
                }
            }
        )
        write_rows(
            "api_load_push",
            [
                f"| API load with push: {args.participants} concurrent scripted participants, "
                f"{args.seconds:.0f} s (state by server-sent events, no polls; clip, answer, "
                f"next, survey; scripted learners, {args.learners} workers) | req/s, latency, "
                f"errors | {rps:.0f} req/s ({n} requests, {load.answers} answers, "
                f"{load.events} events), p50 {p50:.1f} ms, **p99 {p99:.1f} ms**, "
                f"**{errors} errors**; answer -> next query's event p50 "
                f"{percentile(load.push_gaps, 0.5) * 1000:.0f} ms | 0 errors, p99 <= 50 ms "
                f"| {'meets' if errors == 0 and p99 <= 50 else 'misses'} "
                f"| `nice -n 5 .venv/bin/python bench/api_load.py --push` | {machine()} |"
            ],
        )
        return 0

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
    ok = errors == 0 and p99 <= 50
    write_rows(
        "api_load",
        [
            f"| API load: {args.participants} concurrent scripted participants, "
            f"{args.seconds:.0f} s (page loop: state poll every {POLL_S} s, {FAST_S} s after an answer, clip, answer, "
            f"next, survey; scripted learners, {args.learners} workers) | req/s, latency, "
            f"errors | {rps:.0f} req/s ({n} requests, {load.answers} answers), p50 "
            f"{p50:.1f} ms, **p99 {p99:.1f} ms**, **{errors} errors**; one state poll in-process "
            f"without load: p50 {own50:.1f} ms, p99 {own99:.1f} ms | 0 errors, p99 <= 50 ms "
            f"| {'meets' if ok else 'misses'} | `nice -n 5 .venv/bin/python bench/api_load.py` "
            f"| {machine()} |"
        ],
    )
    return 0


def _record_postgresql(args, rps, n, load, p50, p99, errors, own50, own99) -> int:  # noqa: ANN001
    """The PostgreSQL run's row, beside the SQLite one (its own key)."""
    from bench.report import machine, update_results, write_rows

    update_results({"api_pg_p99_ms": round(p99, 1), "api_pg_errors": errors})
    ok = errors == 0 and p99 <= 50
    write_rows(
        "api_load_postgresql",
        [
            f"| API load on PostgreSQL 15 (loopback, fsync off): {args.participants} concurrent "
            f"scripted participants, {args.seconds:.0f} s, the page loop as above, "
            f"{args.learners} workers | req/s, latency, errors | {rps:.0f} req/s ({n} requests, "
            f"{load.answers} answers), p50 {p50:.1f} ms, **p99 {p99:.1f} ms**, **{errors} "
            f"errors**; one state poll in-process without load: p50 {own50:.1f} ms, p99 "
            f"{own99:.1f} ms | 0 errors, p99 <= 50 ms | {'meets' if ok else 'misses'} "
            f"| `nice -n 5 .venv/bin/python bench/api_load.py --database postgresql` "
            f"| {machine()}, load average {os.getloadavg()[0]:.2f} |"
        ],
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

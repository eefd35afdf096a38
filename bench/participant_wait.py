"""How long a participant waits on the machine: from an answer to the next clip playable.

    nice -n 5 .venv/bin/python bench/participant_wait.py            # all four settings
    nice -n 5 .venv/bin/python bench/participant_wait.py --only evaluative-1 --label after
    nice -n 5 .venv/bin/python bench/participant_wait.py --only preference-1 --label before \
        --env DUALGUIDE_RENDER_AHEAD=0 DUALGUIDE_LOOK_AHEAD=0

A real ``dualguide serve`` on loopback with the real learners (Reaching-Sim; evaluative:
EF-50%, preference: DRPL), one study condition per run so a participant trains one
trial. Scripted participants make the page's HTTP calls: after each answer (the POST
returns) they poll the state until the next query appears and download its clip(s) in
full; that moment is "playable". The wait counted is that interval minus the robot's
own motion in it: (steps between the two queries) / decision_hz for evaluative queries
(the clip shows that motion; the person would watch it anyway), 0 for preference
queries (the robot does not move between them). p50 / p95 / max over all answers, for 1
and for 4 concurrent participants (each with its own worker process).

The scripted participant behaves like the page (``static/participant.js``): the page
enables the answer keys as soon as a query is on screen and does not make the person
watch the clips to the end, so the participant here watches each query for ``--look``
seconds (default 1.5 s, shorter than a person watching two 2 s clips and choosing)
and then presses a key; ``--look 0`` is the hardest case for the machine. Its key is
the one ``dualguide bot --teacher oracle`` presses (``app.bot.choose_key``): a
preference query by the task's true reward weights on the two segments' features, an
evaluative query by the learner's hint or "good". The page reads its state every
0.35 s while the robot works, every 0.7 s while a query is shown, and once right after
an answer; this bench reads every 20 ms, so it measures the machine, not the page's
poll period. ``--page-poll`` reads on the page's schedule instead: what a person on the
real page waits.

Budgets are bench-sized (stated in the row): evaluative trials of ``--steps`` steps stay
below Reaching's ``learning_starts`` (500), so they measure stepping, rendering and
encoding, not SAC's gradient steps; preference trials ask ``--queries`` queries from a
pool of ``--pool`` trajectories (Table 5: 120). Baseline runs (``--label before``) set
``DUALGUIDE_RENDER_AHEAD=0`` (the plain renderer) and ``DUALGUIDE_LOOK_AHEAD=0`` (no
preference look-ahead, :mod:`app.workers.look_ahead`); the answer poll of the worker is
0.05 s (server default 0.1 s) in both. Each row's command is the one that ran.
"""

from __future__ import annotations

import argparse
import sqlite3
import statistics
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from app.bot import choose_key  # noqa: E402
from bench.loopback import LoopbackServer, make_study  # noqa: E402
from bench.quantiles import percentile  # noqa: E402
from sim.catalog import REACHING_SIM, env_class  # noqa: E402

TASK = REACHING_SIM.name


@dataclass
class Waits:
    """The waits one participant had (seconds, motion already subtracted)."""

    excess: list[float] = field(default_factory=list)
    elapsed: list[float] = field(default_factory=list)
    motion: list[float] = field(default_factory=list)
    first_query_s: float | None = None
    error: str = ""


def _step_of(db_file: Path, query_id: int) -> int:
    con = sqlite3.connect(db_file, timeout=30)
    try:
        row = con.execute("select step from query where id = ?", (query_id,)).fetchone()
        return int(row[0]) if row else 0
    finally:
        con.close()


def participant(
    url: str,
    token: str,
    db_file: Path,
    hz: float,
    out: Waits,
    timeout: float,
    look: float = 0.0,
    page_poll: bool = False,
) -> None:
    """Go through one trial, recording the wait after every answer.

    page_poll: read the state on the page's schedule (``static/participant.js``) instead
    of every 20 ms: its poll loop reads 0.7 s after a read that saw a query and 0.35 s
    after one that saw none, and an answer is followed by a read at once and then one
    every 0.1 s for up to 1.5 s until a query shows.
    """
    import random

    from learners.preference import true_theta

    api = f"/p/{token}/api"
    deadline = time.monotonic() + timeout
    rng, theta = random.Random(0), list(true_theta(TASK))
    try:
        with httpx.Client(base_url=url, timeout=30.0) as http:
            http.post(f"{api}/start").raise_for_status()
            began = time.monotonic()
            answered_at: float | None = None
            prev_id, prev_step = None, None
            loop_tick: float | None = None  # page_poll: the page's next poll-loop read
            follow: list[float] = []  # page_poll: the reads that follow an answer
            while time.monotonic() < deadline:
                from_loop = True
                if page_poll and loop_tick is not None:
                    if follow and follow[0] <= loop_tick:
                        from_loop, at = False, follow.pop(0)
                    else:
                        at = loop_tick
                    time.sleep(max(0.0, at - time.monotonic()))
                state = http.get(f"{api}/state").json()
                if state["phase"] != "trial":
                    return
                query = state["query"]
                if page_poll and from_loop:
                    loop_tick = time.monotonic() + (0.7 if query is not None else 0.35)
                if query is None or query["id"] == prev_id:
                    if not page_poll:
                        time.sleep(0.02)
                    continue
                follow = []
                for clip in query["clips"]:
                    res = http.get(clip)
                    if res.status_code != 200 or len(res.content) < 100:
                        raise RuntimeError(f"clip {clip}: {res.status_code}")
                ready = time.monotonic()
                step = _step_of(db_file, query["id"]) if query["kind"] == "evaluative" else 0
                if answered_at is None:
                    out.first_query_s = ready - began
                else:
                    motion = max(0, step - prev_step) / hz if query["kind"] == "evaluative" else 0
                    out.elapsed.append(ready - answered_at)
                    out.motion.append(motion)
                    out.excess.append(ready - answered_at - motion)
                time.sleep(look)  # the person watches the clip(s) before pressing a key
                key = choose_key(query, "oracle", rng, theta)
                res = http.post(f"{api}/answer", json={"query_id": query["id"], "key": key})
                answered_at = time.monotonic()
                prev_id, prev_step = query["id"], step
                if page_poll:  # the loop kept reading every 0.7 s while the query was shown
                    while loop_tick is not None and loop_tick <= answered_at:
                        loop_tick += 0.7
                    follow = [answered_at + 0.1 * i for i in range(16)]
            out.error = "timed out"
    except Exception as exc:  # noqa: BLE001 (reported in the figures)
        out.error = repr(exc)


def run_setting(
    guidance: str,
    n: int,
    steps: int,
    queries: int,
    pool: int,
    timeout: float,
    env: dict,
    look: float = 0.0,
    page_poll: bool = False,
) -> dict:
    """One setting (guidance, n participants) on a fresh server; its figures."""
    with tempfile.TemporaryDirectory(prefix="dualguide-wait-") as tmp:
        data = Path(tmp) / "data"
        algo = "ef-50" if guidance == "evaluative" else "drpl"
        budget = steps if guidance == "evaluative" else queries
        tokens = make_study(
            data,
            f"wait {guidance} {n}",
            task=TASK,
            guidance=guidance,
            budget=budget,
            participants=n,
            algos=[algo],
        )
        server_env = {
            "DUALGUIDE_MAX_CONCURRENT_LEARNERS": str(n),
            "DUALGUIDE_EVAL_EPISODES": "0",
            "DUALGUIDE_PREFERENCE_POOL_SIZE": str(pool),
            "DUALGUIDE_ANSWER_POLL_S": "0.05",
            **env,
        }
        server = LoopbackServer(data, learner_factory="", env=server_env)
        server.start()
        try:
            waits = [Waits() for _ in tokens]
            threads = [
                threading.Thread(
                    target=participant,
                    args=(
                        server.url,
                        t,
                        data / "dualguide.db",
                        float(env_class(TASK).decision_hz),
                        w,
                        timeout,
                        look,
                        page_poll,
                    ),
                )
                for t, w in zip(tokens, waits, strict=True)
            ]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            con = sqlite3.connect(data / "dualguide.db", timeout=30)
            failed = con.execute("select error from trial where error is not null").fetchall()
            con.close()
            for (error,) in failed:
                waits[0].error += f" trial error: {error[-600:]}"
        finally:
            server.stop()
    excess = [x for w in waits for x in w.excess]
    firsts = [w.first_query_s for w in waits if w.first_query_s is not None]
    return {
        "guidance": guidance,
        "participants": n,
        "answers": len(excess),
        "p50_s": percentile(excess, 0.5),
        "p95_s": percentile(excess, 0.95),
        "max_s": max(excess) if excess else float("nan"),
        "elapsed_p95_s": percentile([x for w in waits for x in w.elapsed], 0.95),
        "motion_mean_s": statistics.fmean([x for w in waits for x in w.motion] or [0.0]),
        "first_query_s": max(firsts) if firsts else float("nan"),
        "errors": [w.error for w in waits if w.error],
        "budget": budget,
        "algo": algo,
    }


SETTINGS = {
    "evaluative-1": ("evaluative", 1),
    "evaluative-4": ("evaluative", 4),
    "preference-1": ("preference", 1),
    "preference-4": ("preference", 4),
}


def main(argv: list[str] | None = None) -> int:
    """Run the settings, print the figures and record them."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", choices=sorted(SETTINGS), default=None)
    parser.add_argument("--steps", type=int, default=100, help="evaluative trial budget")
    parser.add_argument("--queries", type=int, default=21, help="preference trial budget")
    parser.add_argument("--pool", type=int, default=10, help="preference pool size")
    parser.add_argument("--timeout", type=float, default=300.0, help="per setting")
    parser.add_argument("--label", default="after", choices=["before", "after"])
    parser.add_argument("--look", type=float, default=1.5, help="seconds a person watches")
    parser.add_argument("--env", nargs="*", default=[], help="extra DUALGUIDE_X=v settings")
    parser.add_argument(
        "--page-poll", action="store_true", help="read the state on the page's schedule"
    )
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args(argv)
    env = dict(item.split("=", 1) for item in args.env)
    names = args.only or list(SETTINGS)
    results = {}
    for name in names:
        guidance, n = SETTINGS[name]
        print(f"{name}: running ...", flush=True)
        r = run_setting(
            guidance,
            n,
            args.steps,
            args.queries,
            args.pool,
            args.timeout,
            env,
            args.look,
            args.page_poll,
        )
        r["look_s"] = args.look
        r["env"] = env
        r["pool"] = args.pool
        r["page_poll"] = args.page_poll
        results[name] = r
        print(
            f"{name}: {r['answers']} answers  wait beyond motion p50 {r['p50_s']:.3f} s  "
            f"p95 {r['p95_s']:.3f} s  max {r['max_s']:.3f} s  (elapsed p95 "
            f"{r['elapsed_p95_s']:.3f} s, motion mean {r['motion_mean_s']:.3f} s, first "
            f"query after {r['first_query_s']:.1f} s) errors {r['errors']}",
            flush=True,
        )
        if not args.no_write:
            record(args.label, {name: r}, args.pool)
    return 0


def record(label: str, results: dict, pool: int) -> None:
    """Merge ``results`` into bench/results.json and rewrite this bench's rows."""
    from bench.report import load_results, machine, update_results, write_rows

    stored = load_results().get(f"participant_wait_{label}", {})
    stored.update(results)
    values = {f"participant_wait_{label}": stored}
    if label == "after" and "evaluative-1" in results:
        values["participant_wait_p95_s"] = round(results["evaluative-1"]["p95_s"], 3)
    update_results(values)
    rows = []
    for name in SETTINGS:
        if name not in stored:
            continue
        r = stored[name]
        target = "p95 <= 0.5 s" if r["participants"] == 1 else "(no target)"
        ok = r["p95_s"] <= 0.5
        verdict = ("meets" if ok else "misses") if r["participants"] == 1 else "-"
        budget = (
            f"{r['budget']} steps {r['algo']}"
            if r["guidance"] == "evaluative"
            else f"{r['budget']} queries {r['algo']}, pool {r.get('pool', pool)}"
        )
        what = "render-ahead and look-ahead" if r["guidance"] == "preference" else "render-ahead"
        what = {"before": f"{what} off", "after": f"{what} on"}.get(label, f"{label}, {what}")
        rows.append(
            f"| Participant wait, {what}: {r['guidance']}, "
            f"{r['participants']} participant(s) ({budget}, Reaching-Sim) | answer -> next "
            f"clip playable, minus motion | p50 {r['p50_s']:.3f} s, **p95 {r['p95_s']:.3f} s**, "
            f"max {r['max_s']:.3f} s ({r['answers']} answers; first query after "
            f"{r['first_query_s']:.1f} s; look {r.get('look_s', 0)} s) | {target} | {verdict} "
            f"| `nice -n 5 .venv/bin/python bench/participant_wait.py --label {label} --only "
            f"{name}{_flags(r, label)}` | {machine()} |"
        )
    write_rows(f"participant_wait_{label}", rows)


def _flags(r: dict, label: str) -> str:
    """The command-line flags a stored result ran with (older results: the label's)."""
    if "env" not in r:  # recorded before the flags were stored
        return " --env DUALGUIDE_RENDER_AHEAD=0" if label == "before" else ""
    out = ""
    if r["guidance"] == "preference":
        out += f" --queries {r['budget']} --pool {r['pool']}"
    if r.get("page_poll"):
        out += " --page-poll"
    if r.get("look_s", 1.5) != 1.5:
        out += f" --look {r['look_s']}"
    if r["env"]:
        out += " --env " + " ".join(f"{k}={v}" for k, v in sorted(r["env"].items()))
    return out


if __name__ == "__main__":
    sys.exit(main())

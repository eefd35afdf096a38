"""What a participant waits in a real browser: key press -> next clip playing, and more.

    nice -n 5 .venv/bin/python -m bench.browser_wait                 # all settings, writes results
    nice -n 5 .venv/bin/python -m bench.browser_wait --only evaluative-1 --no-write

(``-m``: run as a file, ``bench/learners.py`` would shadow the ``learners`` package.)

A real ``dualguide serve`` on loopback with the real learners (Reaching-Sim; the demo's
budgets: evaluative trials of ``--steps`` steps, preference trials of ``--queries``
queries), and real pages in Debian's Chromium driven by Playwright. Each scripted
participant presses a key as soon as the clip(s) of a query actually play (every video of
the stage has ``readyState >= 3`` and ``currentTime > 0``), the hardest case for the
machine. Measured in the page (``performance.now()``, or ``Date.now()`` across a reload):

- per answer: from the key press to the next query's clip(s) playing (the last answer of
  a trial, which leads to the trial-done page, is not a wait for a clip);
- per trial: from its last answer's key press to the trial-done page (the learner's last
  steps without a question, its checkpoint, its final evaluation: whatever the worker does
  before the trial counts as done);
- per trial after the first: from the click on "Continue" to the next trial's first clip
  playing;
- cold: on a fresh data folder and an empty pool and clip cache (``DUALGUIDE_CACHE``),
  from the click on "Start" to the first clip playing; once with the participant arriving
  when the server reports its trial workers ready (``/healthz?ready=1``: the fork server
  has imported the learner stack; ``cold_first_trial_s``), once clicking Start the moment
  the server first answers, while they are still starting
  (``cold_first_trial_at_server_start_s``), and once so with the study's first queries
  made ahead, as ``dualguide study create`` makes them (``dualguide study prepare``, run
  and timed before the server starts; for a preference study it draws the task's clip
  cache first: ``cold_first_trial_made_ahead_s``; from the server's launch to that clip
  playing: ``cold_first_clip_since_serve_s``); last, on such a study, arriving when the
  workers are ready (``cold_first_trial_made_ahead_ready_s``): a study made with
  ``dualguide study create`` on a fresh machine and tried at once.

Beside each row, where the CPU went while the participants ran (``bench.proc_cpu``): the
server's process tree (web process, fork server, trial workers), Chromium, and the rest
of the machine, in cores on average, and the server's CPU seconds per answer. ``--look-s
S`` makes each participant watch a query for S seconds before the key (a person's pace;
the recorded figures use 0), ``--no-cold`` skips the cold rows, ``--cold-only`` runs only
them. With ``--only`` or ``--cold-only`` the rows measured replace those of the same
setting in the stored table, and the others stay. ``--repeat N`` runs each warm setting N
times (a fresh server each) and pools the waits. ``--learning-starts N``
makes the evaluative learners train from step N (``bench/training_factory.py``): a
human-study trial trains after every step from its 500th, which these short trials never
reach otherwise.

The warm settings run on a machine whose preference clip cache has been filled, as the
README's first command (``scripts/dev.sh serve``) fills it at set-up, once per machine
(``dualguide prepare-clips --all``; the server does it in the background otherwise:
``app.workers.prepare_clips``; the bench fills Reaching-Sim's first unless
``--no-prepare``). Each run has a fresh data folder, its study made just before its server
starts and tried at once.

Settings: each guidance type with 1 and with 4 concurrent participants (each its own
browser context, each a trial worker), three trials each (the study's conditions).
Figures go to ``bench/results.json`` (``browser_wait_p95_s``: one participant's p95 per guidance
type, ``browser_wait_p95_stress_s``: four participants', ``next_trial_first_clip_p95_s``,
``cold_first_trial_s``, ``server_cpu_per_answer_s``: the server's CPU seconds per answer
with one participant, per guidance type) and to a table in BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.chromium import CHROMIUM  # noqa: E402
from bench.chromium import CHROMIUM_ARGS as BASE_ARGS  # noqa: E402
from bench.loopback import LoopbackServer, make_study  # noqa: E402
from bench.proc_cpu import Split  # noqa: E402

# the clips play without a click: the participant's key press is what is measured
CHROMIUM_ARGS = [*BASE_ARGS, "--autoplay-policy=no-user-gesture-required"]
KEYS = {"evaluative": ["u", "t", "u", "y"], "preference": ["1", "2"]}

# Installed once per page: records when a key goes down and when the stage next plays.
PROBE = """
window.__dg = {pressed: null};
document.addEventListener('keydown', () => {
  window.__dg.pressed = performance.now();
  sessionStorage.setItem('__dg_pressed_epoch', String(Date.now()));  // survives the reload
}, {capture: true});
"""
# With --trace: when the page's answer request returns, each pushed state arrives (with its
# query's id) and each clip's video events fire, as console lines ``DG|event|ms|detail``.
TRACE = """
(() => {
  const log = (name, extra) => console.log(`DG|${name}|${performance.now().toFixed(1)}|${extra ?? ''}`);
  document.addEventListener('keydown', () => log('key'), {capture: true});
  const fetch0 = window.fetch;
  window.fetch = async function (url, opts) {
    const answer = String(url).includes('/api/answer');
    const res = await fetch0.apply(this, arguments);
    if (answer) log('answer stored');
    return res;
  };
  const listen = EventSource.prototype.addEventListener;
  EventSource.prototype.addEventListener = function (type, fn, o) {
    return listen.call(this, type, function (ev) {
      let q = ''; try { q = (JSON.parse(ev.data).query || {}).id ?? ''; } catch (e) {}
      log('state pushed', q);
      return fn.apply(this, arguments);
    }, o);
  };
  for (const e of ['loadstart', 'canplay', 'playing']) {
    document.addEventListener(e, (ev) => log(e, ev.target.id), {capture: true});
  }
})();
"""

# True once the stage shows query `last`'s successor, or the trial-done page.
NEXT_PLAYING = """
(last) => {
  if (document.getElementById('trial-done')) {
    return {done: true, epoch: Date.now(), pressed: Number(sessionStorage.getItem('__dg_pressed_epoch'))};
  }
  const stage = document.getElementById('stage');
  if (!stage || !stage.dataset.query || stage.dataset.query === last) return false;
  const videos = [...stage.querySelectorAll('video')].filter(v => v.offsetParent !== null);
  if (!videos.length || !videos.every(v => v.readyState >= 3 && v.currentTime > 0)) return false;
  const answer = document.querySelector('.answer');
  if (!answer || answer.disabled) return false;
  return {query: stage.dataset.query, at: performance.now(), epoch: Date.now()};
}
"""


@dataclass
class Waits:
    """Seconds measured for one setting."""

    answers: list[float] = field(default_factory=list)
    next_trial: list[float] = field(default_factory=list)
    # the last answer of a trial -> its trial-done page (the learner's last steps, its
    # checkpoint and whatever else the worker does before the trial counts as done)
    trial_done: list[float] = field(default_factory=list)
    first_clip: list[float] = field(default_factory=list)
    # the server's launch -> the first clip playing (cold rows)
    since_launch: list[float] = field(default_factory=list)
    # CPU seconds while the participants ran (bench.proc_cpu.Split): server tree, browser
    cpu: dict[str, float] = field(default_factory=dict)


async def _until(page, script: str, arg=None, timeout_s: float = 300.0):  # noqa: ANN001, ANN202
    handle = await page.wait_for_function(script, arg=arg, timeout=timeout_s * 1000, polling="raf")
    return await handle.json_value()


async def participant(  # noqa: ANN001
    browser,
    url: str,
    token: str,
    guidance: str,
    waits: Waits,
    read_s: float = 0.0,
    look_s: float = 0.0,
    look_through: float | None = None,
    launched: float | None = None,
    trace: list[str] | None = None,
) -> None:
    """One person: instructions -> every trial, pressing keys as soon as clips play.

    read_s: seconds spent on the instructions and on each trial's result page before
    clicking (0: at once, the hardest case; a person reads for longer).
    look_s: seconds watching each query's clip(s) before pressing its key (0: at once).
    look_through: if set, the key comes this many seconds after the clip(s) have played
        through once (their longest ``duration``), instead of after ``look_s``.
    launched: the wall time the server was launched at (``since_launch`` is measured).
    trace: if given, the page's ``TRACE`` lines are appended to it.
    """
    context = await browser.new_context(viewport={"width": 1280, "height": 720})
    page = await context.new_page()
    await page.add_init_script(PROBE)
    if trace is not None:
        await page.add_init_script(TRACE)
        page.on("console", lambda m: trace.append(m.text) if m.text.startswith("DG|") else None)
    await page.goto(f"{url}/p/{token}")
    await asyncio.sleep(read_s)
    began = time.time()
    await page.click("#start")
    keys, pressed, last = KEYS[guidance], 0, ""
    first_of_trial, pressed_in_trial = True, False
    while True:
        seen = await _until(page, NEXT_PLAYING, last)
        if seen.get("done"):
            if pressed_in_trial and seen.get("pressed"):
                waits.trial_done.append((seen["epoch"] - seen["pressed"]) / 1000)
            if await page.locator("#next").count() == 0:
                break
            await asyncio.sleep(read_s)
            clicked = time.time()
            await page.click("#next")
            try:
                await page.wait_for_selector("#trial, #survey, #thanks", timeout=60_000)
            except Exception:  # noqa: BLE001 (the page reloads: retry once)
                await page.wait_for_load_state()
            if await page.locator("#trial").count() == 0:
                break
            pressed_in_trial = False
            seen = await _until(page, NEXT_PLAYING, "")
            waits.next_trial.append(seen["epoch"] / 1000 - clicked)
            last = seen["query"]
        elif first_of_trial:
            waits.first_clip.append(seen["epoch"] / 1000 - began)
            if launched is not None:
                waits.since_launch.append(seen["epoch"] / 1000 - launched)
            last = seen["query"]
        else:
            pressed_at = await page.evaluate("() => window.__dg.pressed")
            waits.answers.append((seen["at"] - pressed_at) / 1000)
            last = seen["query"]
        first_of_trial = False
        if look_through is not None:
            longest = await page.evaluate(
                "() => Math.max(0, ...[...document.querySelectorAll('#stage video')]"
                ".map(v => v.duration || 0))"
            )
            await asyncio.sleep(longest + look_through)
        elif look_s:
            await asyncio.sleep(look_s)
        await page.keyboard.press(keys[pressed % len(keys)])
        pressed, pressed_in_trial = pressed + 1, True
    await context.close()


async def run_setting(guidance: str, n: int, args: argparse.Namespace) -> tuple[Waits, float]:
    """One server, ``n`` participants at once; (waits, load average during the run)."""
    from playwright.async_api import async_playwright

    with tempfile.TemporaryDirectory(prefix="dg-browser-") as tmp:
        data = Path(tmp) / "data"
        budget = args.steps if guidance == "evaluative" else args.queries
        tokens = make_study(data, f"browser {guidance}", guidance=guidance, budget=budget,
                            participants=n)  # fmt: skip
        env = {"DUALGUIDE_MAX_CONCURRENT_LEARNERS": str(max(n * args.slots, 2))}
        if args.cold:
            env["DUALGUIDE_CACHE"] = str(Path(tmp) / "cache")
        factory = ""
        if args.learning_starts is not None:  # the learners train from this step on
            factory = str(ROOT / "bench" / "training_factory.py")
            env["DUALGUIDE_BENCH_LEARNING_STARTS"] = str(args.learning_starts)
        if getattr(args, "made_ahead", False):  # as `dualguide study create` does
            took = prepare_first_queries(data, env, factory)
            print(f"  first queries made ahead in {took:.1f} s", flush=True)
        server = LoopbackServer(data, learner_factory=factory, env=env, nice=args.nice)
        started, launched = time.monotonic(), time.time()
        server.start()
        if args.wait_ready:  # participants arrive once the server says its workers are ready
            wait_ready(server.url)
            print(f"  workers ready {time.monotonic() - started:.1f} s after the start", flush=True)
        try:
            async with async_playwright() as p:
                browser = await p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
                waits = Waits()
                split = Split(server.process.pid)
                split.start()
                await asyncio.gather(
                    *(
                        participant(
                            browser,
                            server.url,
                            t,
                            guidance,
                            waits,
                            args.read_s,
                            args.look_s,
                            launched=launched if args.cold else None,
                            trace=getattr(args, "trace_lines", None),
                        )  # fmt: skip
                        for t in tokens
                    )
                )
                waits.cpu = split.stop()  # before the browser closes (its CPU goes with it)
                await browser.close()
            load = os.getloadavg()[0]
        finally:
            server.stop()
    return waits, load


def trace_table(lines: list[str]) -> list[str]:
    """Per answer, the milliseconds from the key to each traced event's first time after it
    (the new query's push: the first pushed state with another query): median, p90, max."""
    answers: list[dict[str, float]] = []
    shown = ""
    for line in lines:
        _, name, at, detail = (line.split("|") + [""])[:4]
        t = float(at)
        if name == "key":
            answers.append({"key": t})
            continue
        if not answers:
            continue
        a = answers[-1]
        if name == "state pushed":
            name = "next query pushed" if detail and detail != shown else "state pushed"
            if detail:
                shown = detail
        elif name in ("loadstart", "canplay", "playing"):
            name = f"{name} {detail}"
        a.setdefault(name, t - a["key"])
    names: dict[str, list[float]] = {}
    for a in answers:
        for name, ms in a.items():
            if name != "key":
                names.setdefault(name, []).append(ms)
    out = [
        "| after the key (ms) | answers | median | p90 | max |",
        "| --- | --- | --- | --- | --- |",
    ]
    for name, v in sorted(names.items(), key=lambda kv: statistics.median(kv[1])):
        v.sort()
        p90 = v[max(0, int(0.9 * len(v)) - 1)]
        out.append(f"| {name} | {len(v)} | {statistics.median(v):.0f} | {p90:.0f} | {v[-1]:.0f} |")
    return out


def prepare_first_queries(data: Path, env: dict[str, str], factory: str) -> float:
    """``dualguide study prepare`` for the study in ``data``, as a user runs it (seconds)."""
    import subprocess

    began = time.monotonic()
    subprocess.run(
        [sys.executable, "-c", "from app.cli import main; main()", "study", "prepare",
         "--study", "1", "--data-dir", str(data)],
        cwd=ROOT, check=True, stdout=subprocess.DEVNULL,
        env={**os.environ, **env, "DUALGUIDE_LEARNER_FACTORY": factory},
    )  # fmt: skip
    return time.monotonic() - began


def pooled(runs: list[Waits]) -> Waits:
    """The waits of repeated runs of one setting together (CPU seconds and wall time add)."""
    out = Waits()
    for w in runs:
        out.answers += w.answers
        out.next_trial += w.next_trial
        out.trial_done += w.trial_done
        out.first_clip += w.first_clip
        out.since_launch += w.since_launch
        for key, value in w.cpu.items():
            out.cpu[key] = value if key == "cores" else out.cpu.get(key, 0.0) + value
    return out


def wait_ready(url: str, timeout_s: float = 120.0) -> None:
    """Until ``/healthz?ready=1`` answers 200 (the worker fork server has warmed up)."""
    import httpx

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if httpx.get(f"{url}/healthz", params={"ready": 1}, timeout=5.0).status_code == 200:
            return
        time.sleep(0.1)
    raise RuntimeError(f"the server's workers were not ready within {timeout_s} s")


def p95(values: list[float]) -> float:
    """The 95th percentile (inclusive method; the max below 20 values)."""
    if len(values) < 2:
        return values[0] if values else float("nan")
    return statistics.quantiles(values, n=20, method="inclusive")[-1]


def row(name: str, waits: Waits, load: float) -> str:
    """A Markdown table row for one setting."""
    a = waits.answers
    fmt = lambda x: f"{x:.3f}"  # noqa: E731
    return (
        f"| {name} | {len(a)} | {fmt(statistics.median(a)) if a else '-'} | "
        f"{fmt(p95(a)) if a else '-'} | {fmt(max(a)) if a else '-'} | "
        f"{fmt(p95(waits.trial_done)) if waits.trial_done else '-'} | "
        f"{fmt(p95(waits.next_trial)) if waits.next_trial else '-'} | "
        f"{fmt(max(waits.first_clip)) if waits.first_clip else '-'} | {load:.1f} | {cpu_cell(waits)} |"
    )


def cpu_cell(waits: Waits) -> str:
    """Where the machine's CPU went while the participants ran (see ``cpu_shares``)."""
    c = cpu_shares(waits)
    if not c:
        return "-"
    return (
        f"server {c['server_cores']:.2f} + browser {c['browser_cores']:.2f} + other "
        f"{c['other_cores']:.2f} of {c['cores']} cores; server {c['server_cpu_s_per_answer']:.3f} "
        f"s/answer ({100 * c['web_share_of_server']:.0f} % of it the web process)"
    )


def cpu_shares(waits: Waits) -> dict[str, float]:
    """Cores in use on average (CPU seconds / wall seconds) by the server's tree (web
    process, fork server, trial workers), by Chromium, and by everything else; and the
    server's CPU seconds per answer."""
    c = waits.cpu
    if not c or not c.get("wall_s"):
        return {}
    wall = c["wall_s"]
    return {
        "wall_s": wall,
        "cores": c["cores"],
        "server_cores": round(c["server_cpu_s"] / wall, 3),
        "browser_cores": round(c["browser_cpu_s"] / wall, 3),
        "other_cores": round(c["other_cpu_s"] / wall, 3),
        "server_cpu_s_per_answer": round(c["server_cpu_s"] / max(1, len(waits.answers)), 4),
        "web_share_of_server": round(c.get("web_cpu_s", 0.0) / max(1e-9, c["server_cpu_s"]), 3),
    }


def main() -> None:
    """Run the settings, print the table, store the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", action="append", help="e.g. evaluative-1, preference-4")
    parser.add_argument("--steps", type=int, default=30, help="evaluative trial budget")
    parser.add_argument("--queries", type=int, default=6, help="preference trial budget")
    parser.add_argument("--nice", type=int, default=0, help="niceness of the server")
    parser.add_argument("--no-write", action="store_true", help="print only")
    parser.add_argument(
        "--read-s",
        type=float,
        default=0.0,
        help="seconds on the instructions and result pages before clicking (0: at once)",
    )
    parser.add_argument(
        "--look-s",
        type=float,
        default=0.0,
        help="seconds watching each query before the key (0: at once, the recorded figure)",
    )
    parser.add_argument("--no-cold", action="store_true", help="skip the cold-machine rows")
    parser.add_argument("--cold-only", action="store_true", help="only the cold-machine rows")
    parser.add_argument(
        "--cold-case",
        action="append",
        choices=("ready", "at_start", "made_ahead", "made_ahead_ready"),
        help="only these cold rows (default: all four)",
    )
    parser.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="run each warm setting this many times (a fresh server each) and pool its "
        "waits: a p95 of 50 answers is their third largest",
    )
    parser.add_argument(
        "--learning-starts",
        type=int,
        default=None,
        help="evaluative learners train (8 gradient steps per step on Reaching-Sim) from this "
        "step on (bench/training_factory.py; default: the preset's 500, past these trials)",
    )
    parser.add_argument(
        "--slots",
        type=int,
        default=1,
        help="worker slots (max_concurrent_learners) per participant (2: room for each "
        "participant's next trial to start ahead)",
    )
    parser.add_argument(
        "--no-prepare",
        action="store_true",
        help="do not fill the machine's preference clip cache before the warm settings",
    )
    parser.add_argument(
        "--trace",
        action="store_true",
        help="also print where each answer's wait went (the page's answer request, pushed "
        "states, video events; TRACE), pooled over the settings run",
    )
    args = parser.parse_args()
    args.trace_lines = [] if args.trace else None
    if not args.no_prepare:
        # what a server does in the background for its preference studies, once per
        # machine (app.workers.prepare_clips); the cold setting starts from an empty cache
        from app.workers.prepare_clips import prepare
        from sim.catalog import REACHING_SIM

        print("clip cache:", prepare(REACHING_SIM.name), flush=True)
    settings = [(g, n) for g in ("evaluative", "preference") for n in (1, 4)]
    if args.only:
        settings = [s for s in settings if f"{s[0]}-{s[1]}" in args.only]
    if args.cold_only:
        settings = []
    header = [
        "| setting | answers | key -> next clip p50 (s) | p95 (s) | max (s) "
        "| last key -> trial done p95 (s) | Continue -> next trial's clip p95 (s) "
        "| first clip after Start, max (s) | load | CPU while the participants ran |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    rows, results = [], {"browser_wait_cpu": {}}
    all_next: list[float] = []
    all_done: list[float] = []
    for guidance, n in settings:
        args.cold, args.wait_ready = False, False
        runs = [asyncio.run(run_setting(guidance, n, args)) for _ in range(max(1, args.repeat))]
        waits, load = pooled([w for w, _ in runs]), max(load for _, load in runs)
        name = f"{guidance}, {n} participant{'s' * (n > 1)}"
        if len(runs) > 1:
            name += f" ({len(runs)} runs pooled)"
        rows.append(row(name, waits, load))
        results["browser_wait_cpu"][f"{guidance}-{n}"] = cpu_shares(waits)
        if n == 1:  # the server's CPU seconds per answer, one participant (its own cost)
            per_answer = results["browser_wait_cpu"][f"{guidance}-{n}"].get(
                "server_cpu_s_per_answer"
            )
            results.setdefault("server_cpu_per_answer_s", {})[guidance] = per_answer
        print(rows[-1], flush=True)
        print(
            f"  Continue -> first clip (s): {[round(x, 2) for x in waits.next_trial]}; "
            f"slowest answers (s): {[round(x, 2) for x in sorted(waits.answers)[-5:]]}",
            flush=True,
        )
        # The figure of a guidance type: its one-participant p95 (the four-participant
        # rows, four Chromiums on the server's two cores, are a stress row)
        key = "browser_wait_p95_s" if n == 1 else "browser_wait_p95_stress_s"
        results.setdefault(key, {})[guidance] = p95(waits.answers)
        all_next += waits.next_trial
        all_done += waits.trial_done
    # Cold: a fresh data folder and pool and clip cache, one preference participant and one
    # evaluative; first once the server says its workers are ready (``/healthz``: the fork
    # server has imported and warmed up the learner stack, a few seconds after the start),
    # then clicking Start the moment the server first answers, during that warm-up.
    # Then the same clicking Start at once on a study whose first queries were made
    # ahead (``dualguide study create`` / ``study prepare``, before the server starts);
    # last, on such a study, arriving once the workers are ready.
    cold: dict[str, list[float]] = {
        "ready": [],
        "at_start": [],
        "made_ahead": [],
        "made_ahead_ready": [],
    }
    since_serve: list[float] = []
    cases = {
        "ready": (True, False, "server ready"),
        "at_start": (False, False, "Start at the server's start"),
        "made_ahead": (False, True, "Start at the server's start, first queries made ahead"),
        "made_ahead_ready": (True, True, "server ready, first queries made ahead"),
    }
    if args.cold_case:
        cases = {case: cases[case] for case in args.cold_case}
    for case, (wait, made_ahead, when) in () if args.no_cold else cases.items():
        for guidance in ("preference", "evaluative"):
            if args.only and not any(o.startswith(guidance) for o in args.only):
                continue
            args.cold, args.wait_ready, args.made_ahead = True, wait, made_ahead
            waits, load = asyncio.run(run_setting(guidance, 1, args))
            cold[case].append(waits.first_clip[0])
            if made_ahead and not wait:
                since_serve += waits.since_launch
            rows.append(row(f"{guidance}, cold machine, {when}", waits, load))
            print(rows[-1], f"(server launch -> first clip {waits.since_launch})", flush=True)
    args.wait_ready = args.made_ahead = False
    if all_next:
        results["next_trial_first_clip_p95_s"] = p95(all_next)
    if all_done:
        results["trial_done_p95_s"] = p95(all_done)
    for case, key in (
        ("ready", "cold_first_trial_s"),
        ("at_start", "cold_first_trial_at_server_start_s"),
        ("made_ahead", "cold_first_trial_made_ahead_s"),
        ("made_ahead_ready", "cold_first_trial_made_ahead_ready_s"),
    ):
        if cold[case]:
            results[key] = max(cold[case])
    if since_serve:
        results["cold_first_clip_since_serve_s"] = max(since_serve)
    print("\n".join(header + rows))
    print(results)
    if args.trace_lines:
        print("\n".join(trace_table(args.trace_lines)))
    if not args.no_write:
        from bench.report import update_results, write_rows

        update_results(results)
        command = "nice -n 5 .venv/bin/python -m bench.browser_wait"
        if args.repeat > 1:
            command += f" --repeat {args.repeat}"
        title = f"\n**Browser wait** (`{command}`)\n"
        if args.only or args.cold_only:  # the other settings' rows stay
            flags = " ".join(sys.argv[1:])
            when = time.strftime("%Y-%m-%d")
            rerun = (
                f"rows of `nice -n 5 .venv/bin/python -m bench.browser_wait {flags}` rerun {when}"
            )
            title, rows = merged_rows(rows, rerun)
        write_rows("browser_wait", [title, *header, *rows])


def merged_rows(rows: list[str], rerun: str) -> tuple[str, list[str]]:
    """The stored table's title, with ``rerun`` said, and its rows with those of the same
    settings replaced by ``rows``."""
    from bench.report import load_results

    def setting(line: str) -> str:
        return line.split("|")[1].strip().split(" (")[0]

    stored = load_results().get("_rows", {}).get("browser_wait", [])
    title = stored[0] if stored and not stored[0].startswith("|") else "\n**Browser wait**\n"
    title = title.rstrip().removesuffix(")").split("; rows of `")[0] + f"; {rerun})\n"
    old = [line for line in stored if line.startswith("| ") and not line.startswith("| setting")]
    old = [line for line in old if not line.startswith("| ---")]
    new = {setting(line): line for line in rows}
    out = [new.pop(setting(line), line) for line in old]
    return title, out + list(new.values())


if __name__ == "__main__":
    main()

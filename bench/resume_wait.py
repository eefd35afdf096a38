"""A participant's wait in Chromium after the study server is SIGKILLed and started again.

    nice -n 5 .venv/bin/python -m bench.resume_wait                  # 3 runs per case, writes
    nice -n 5 .venv/bin/python -m bench.resume_wait --repeat 1 --no-write

A real ``dualguide serve`` on 127.0.0.1 (a fresh temporary data folder per run, the real
learners, one evaluative participant of a ``--steps``-step Reaching-Sim trial) and the
participant's page in Debian's Chromium, driven by Playwright as ``bench.browser_wait``
drives it: each key pressed ``--look-s`` seconds after the query's clip starts to play
(each setting its own rows: 1.5 s, a person's look, as ``bench/participant_wait.py``'s
participants, and 0, the key the moment the clip plays). After ``--answers`` answers
the bench sends SIGKILL to the server's whole process group (the web process, its fork
server, the trial workers: the server runs in a process group of its own), in one of two
cases, each its own row:

- ``shown``: while a query is shown and not yet answered;
- ``answered``: the moment the answer to a query has come back stored (HTTP 200), while
  the page waits for the next clip.

Then it starts ``dualguide serve`` again on the same data folder and port, and measures in
the page (``Date.now()`` against the clock read just before the new process starts):

- ``contact_s``: to the page's first reply from the new server (a state poll's 200 or 304,
  or the push stream's; timed by Playwright's response event, not in the page);
- ``first_query_s``: to the first query playing after the restart (answerable, its clip
  playing, drawn by the page from the new server's state: the bench blanks the stage's
  ``data-query`` right before the restart and the page's next render sets it), which may
  be the query shown at the kill, shown again; its query id and seq are recorded (in case
  ``answered`` the next query may have reached the page between the answer's reply and
  the kill: it is then not blanked, the run says so, and the figure is its clip playing);
- ``new_query_s``: to the first query with a seq greater than any the page showed before
  the kill (in case ``shown`` the participant answers the query shown again first).

The page has to recover by itself (its state poll, its push stream reconnecting). If no
query plays within ``--recover-s`` seconds of the restart, the bench says so, reloads the
page, measures on, and records the reload (``reloaded``); the page's own reloads are
counted too (``page_reloads``). After the run every answer the page had back as stored
(before the kill and after) must be in the database with its key (``answers_lost``), and
no process of the killed group may be left (``survivors``).

Figures go to ``bench/results.json``: ``resume_after_kill_s`` (the largest ``new_query_s``
of case ``answered`` over the runs at a person's look; the target is <= 3 s),
``resume_after_kill_key_at_once_s`` (the same, each key at once) and ``resume_after_kill`` (every
case's figures, per run and p50 / max, with the 1-minute load average; the host's speed is
added by ``bench.report``), and a table in BENCHMARKS.md (``resume_wait``).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
import sqlite3
import statistics
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.browser_wait import (  # noqa: E402
    CHROMIUM,
    CHROMIUM_ARGS,
    KEYS,
    NEXT_PLAYING,
    _until,
    wait_ready,
)
from bench.loopback import LoopbackServer, make_study  # noqa: E402
from bench.proc_cpu import processes, tree  # noqa: E402

CASES = {
    "shown": "killed while a query is shown, not yet answered",
    "answered": "killed the moment an answer came back stored, the page waiting for the next clip",
}
TARGET_S = 3.0
LOOK_S = 1.5  # a person's look at a query before the key (as bench/participant_wait.py's)
# Set by the page's render only: blanked before the restart, it marks a query drawn anew.
BLANK_STAGE = "() => { const s = document.getElementById('stage'); if (s) s.dataset.query = ''; }"
SHOWN_QUERY = "() => (document.getElementById('stage') || {dataset: {}}).dataset.query || ''"


@dataclass
class Seen:
    """A query playing in the page after the restart, and when."""

    query_id: int
    seq: int
    after_s: float  # from the new process's start


@dataclass
class Run:
    """One kill and restart: where it hit, and what the page then waited."""

    case: str
    look_s: float = 0.0  # how long each query was looked at before its key (and the kill)
    killed_query: int = 0  # the query shown (shown) or just answered (answered) at the kill
    killed_seq: int = 0
    max_seq_before: int = -1  # the largest seq the page showed before the kill
    answers_before: int = 0  # answers stored (HTTP 200 in the page) before the kill
    next_shown_at_kill: bool = False  # answered: the next query was on the page at the kill
    processes_killed: int = 0
    survivors: int = 0  # processes of the killed group still there 10 s after the kill
    restart_s: float | None = None  # new process start -> the server answers HTTP
    # new process start -> the page's first reply from the new server (a state poll's 200
    # or 304, or the push stream's), seen by Playwright
    contact_s: float | None = None
    contact: str = ""  # what that reply was
    first: Seen | None = None
    new: Seen | None = None
    reloaded: bool = False  # the bench had to reload the page
    page_reloads: int = 0  # the page's own reloads after the kill
    answers_stored: int = 0
    answers_lost: list[int] = field(default_factory=list)
    load: float | None = None
    note: str = ""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line (see the module's docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per case, a fresh server each")
    parser.add_argument("--only", choices=list(CASES), action="append", help="one case only")
    parser.add_argument(
        "--answers", type=int, default=3, help="queries answered before the kill's query"
    )
    parser.add_argument(
        "--steps", type=int, default=60, help="the trial's budget (its end is past the kill)"
    )
    parser.add_argument(
        "--recover-s",
        type=float,
        default=60.0,
        help="seconds the page gets to show a query by itself before the bench reloads it",
    )
    parser.add_argument(
        "--look-s",
        type=float,
        nargs="+",
        default=[LOOK_S, 0.0],
        help="seconds the participant looks at each query before the key (and before the"
        " kill in case shown), one setting each; 0: the key the moment its clip plays",
    )
    parser.add_argument("--nice", type=int, default=0, help="niceness of the server")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.answers < 1:
        parser.error("--repeat and --answers must be at least 1")
    return args


def seq_of(db_file: Path, query_id: int) -> int:
    """The query's seq in its trial, from the data folder's database."""
    con = sqlite3.connect(db_file)
    try:
        row = con.execute("select seq from query where id = ?", (query_id,)).fetchone()
    finally:
        con.close()
    if row is None:
        raise LookupError(f"query {query_id} is not in {db_file}")
    return int(row[0])


def lost_answers(db_file: Path, acked: dict[int, str]) -> list[int]:
    """The query ids of ``acked`` answers that the database lacks or holds with another key."""
    con = sqlite3.connect(db_file)
    try:
        stored = dict(con.execute("select query_id, key from response").fetchall())
    finally:
        con.close()
    return sorted(q for q, key in acked.items() if str(stored.get(q, "")).upper() != key.upper())


def kill_group(server: LoopbackServer) -> tuple[int, int]:
    """SIGKILL the server's process group; (processes it had, processes left after 10 s)."""
    pid = server.process.pid
    members = tree(pid, processes())
    os.killpg(pid, signal.SIGKILL)
    server.kill()  # reaps the web process and closes its log
    deadline = time.monotonic() + 10
    left = members
    while left and time.monotonic() < deadline:
        left = {p for p in members if _alive(p)}
        time.sleep(0.05)
    return len(members), len(left)


def _alive(pid: int) -> bool:
    try:
        raw = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return raw[raw.rindex(")") + 2] != "Z"  # a zombie has died, only its parent must reap it


class Page:
    """The participant's page: shows queries, presses keys, remembers the stored answers."""

    def __init__(self, page, db_file: Path, say) -> None:  # noqa: ANN001
        self.page, self.db_file, self.say = page, db_file, say
        self.acked: dict[int, str] = {}
        self.pressed = 0
        self.reloads = 0
        self.restarted: float | None = None  # when the new process started (epoch seconds)
        self.contact: tuple[float, str] | None = None
        page.on("response", self._response)
        page.on("framenavigated", self._navigated)

    def _response(self, response) -> None:  # noqa: ANN001
        request = response.request
        if self.restarted is not None and self.contact is None:
            what = next((w for w in ("/api/state", "/api/events") if w in response.url), "")
            if what and response.status in (200, 304):
                self.contact = (time.time() - self.restarted, f"{what} {response.status}")
        if request.method == "POST" and response.url.endswith("/api/answer"):
            if response.status == 200:
                body = request.post_data_json
                self.acked[int(body["query_id"])] = str(body["key"])

    def _navigated(self, frame) -> None:  # noqa: ANN001
        if frame == self.page.main_frame:
            self.reloads += 1

    async def next_query(self, last: str, timeout_s: float = 300.0) -> tuple[int, int, float]:
        """Until a query other than ``last`` plays: (query id, seq, epoch seconds)."""
        seen = await _until(self.page, NEXT_PLAYING, last, timeout_s=timeout_s)
        if seen.get("done"):
            raise RuntimeError("the trial ended: give it a larger --steps")
        query = int(seen["query"])
        return query, seq_of(self.db_file, query), seen["epoch"] / 1000

    async def press(self) -> None:
        keys = KEYS["evaluative"]
        await self.page.keyboard.press(keys[self.pressed % len(keys)])
        self.pressed += 1

    async def press_until_stored(self) -> None:
        """Press the key and wait for the answer's reply (it is stored when it comes)."""
        is_answer = lambda r: r.url.endswith("/api/answer") and r.request.method == "POST"  # noqa: E731
        async with self.page.expect_response(is_answer) as reply:
            await self.press()
        if (await reply.value).status != 200:
            raise RuntimeError(f"the answer was refused: {(await reply.value).status}")


async def _before_kill(page: Page, run: Run, answers: int, look_s: float = 0.0) -> None:
    """Answer ``answers`` queries, then get to the kill's moment of ``run.case``; each
    query looked at for ``look_s`` first (the kill's too)."""
    last, max_seq = "", -1
    for i in range(answers + 1):
        query, seq, _ = await page.next_query(last)
        last, max_seq = str(query), max(max_seq, seq)
        await asyncio.sleep(look_s)
        if i < answers:  # the last one is the kill's query
            await page.press()
    run.killed_query, run.killed_seq, run.max_seq_before = int(last), max_seq, max_seq
    if run.case == "answered":
        await page.press_until_stored()


async def _after_restart(page: Page, run: Run, started: float, recover_s: float) -> None:
    """Measure the first query and the first new query playing after the restart."""
    from playwright.async_api import TimeoutError as PlaywrightTimeout

    try:
        query, seq, at = await page.next_query("", timeout_s=recover_s)
    except PlaywrightTimeout:
        run.reloaded = True
        page.say(f"  the page showed no query {recover_s:.0f} s after the restart: reloading it")
        await page.page.reload()
        page.reloads -= 1  # (not the page's own)
        query, seq, at = await page.next_query("")
    run.first = Seen(query, seq, round(at - started, 3))
    for _ in range(5):
        if seq > run.max_seq_before:
            run.new = Seen(query, seq, round(at - started, 3))
            return
        await page.press()
        query, seq, at = await page.next_query(str(query))
    run.note = "no new query after 5 answers"


async def one_run(case: str, args: argparse.Namespace, say, look_s: float = 0.0) -> Run:  # noqa: ANN001
    """A fresh server and data folder: answer, kill, restart, measure."""
    from playwright.async_api import TimeoutError as PlaywrightTimeout
    from playwright.async_api import async_playwright

    run = Run(case, look_s=look_s)
    with tempfile.TemporaryDirectory(prefix="dg-resume-") as tmp:
        data = Path(tmp) / "data"
        (token,) = make_study(data, f"resume {case}", budget=args.steps)
        server = LoopbackServer(
            data,
            learner_factory="",
            env={"DUALGUIDE_MAX_CONCURRENT_LEARNERS": "2"},
            nice=args.nice,
            preexec_fn=os.setpgrp,  # its own process group: the fork server and workers join it
        )
        server.start()
        wait_ready(server.url)
        try:
            async with async_playwright() as p:
                browser = await p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
                context = await browser.new_context(viewport={"width": 1280, "height": 720})
                page = Page(await context.new_page(), data / "dualguide.db", say)
                await page.page.goto(f"{server.url}/p/{token}")
                await page.page.click("#start")
                await _before_kill(page, run, args.answers, run.look_s)
                run.processes_killed, run.survivors = kill_group(server)
                run.answers_before = len(page.acked)
                say(
                    f"  {case}: killed {run.processes_killed} processes at query seq {run.killed_seq}"
                )
                page.reloads = 0
                shown = await page.page.evaluate(SHOWN_QUERY)
                if run.case == "answered" and shown not in ("", str(run.killed_query)):
                    # the next query reached the page between the answer's reply and the
                    # kill: it is not blanked (an unchanged state renders nothing again),
                    # and its clip playing, from either server, is the figure
                    run.next_shown_at_kill = True
                else:
                    await page.page.evaluate(BLANK_STAGE)
                started = page.restarted = time.time()
                restart = asyncio.create_task(asyncio.to_thread(server.start))
                try:
                    await _after_restart(page, run, started, args.recover_s)
                except PlaywrightTimeout as exc:
                    run.note = f"no query after the reload: {exc}"
                run.restart_s = round(await restart, 3)
                run.page_reloads = page.reloads
                if page.contact:
                    run.contact_s, run.contact = round(page.contact[0], 3), page.contact[1]
                run.answers_stored = len(page.acked)
                run.answers_lost = lost_answers(data / "dualguide.db", page.acked)
                run.load = round(os.getloadavg()[0], 2)
                await browser.close()
        finally:
            server.stop()
    return run


def spread(values: list[float]) -> dict[str, float | None]:
    """p50 and max of ``values`` (None when there are none)."""
    if not values:
        return {"p50": None, "max": None}
    return {"p50": round(statistics.median(values), 3), "max": round(max(values), 3)}


def summary(runs: list[Run]) -> dict:
    """The figures of one case's runs: p50 / max of each wait, and every run."""
    firsts = [r.first.after_s for r in runs if r.first]
    news = [r.new.after_s for r in runs if r.new]
    return {
        "runs": [asdict(r) for r in runs],
        "first_query_s": spread(firsts),
        "new_query_s": spread(news),
        "restart_s": spread([r.restart_s for r in runs if r.restart_s is not None]),
        "contact_s": spread([r.contact_s for r in runs if r.contact_s is not None]),
        "measured": len(news),
        "reloaded": sum(r.reloaded for r in runs),
        "answers_lost": sum(len(r.answers_lost) for r in runs),
        "survivors": sum(r.survivors for r in runs),
        "load_average_1min": spread([r.load for r in runs if r.load is not None]),
    }


def setting(case: str, look_s: float) -> str:
    """The key of a case at a look (``bench/results.json``, the table's first column)."""
    return f"{case}, look {look_s:g} s"


def results(by_case: dict[str, list[Run]]) -> dict:
    """``bench/results.json``'s keys: the headline figures and every setting's figures.

    ``resume_after_kill_s``: the answered case's largest wait for a new query at a
    person's look (``LOOK_S``); ``resume_after_kill_key_at_once_s``: the same with each
    key pressed the moment its clip plays.
    """
    out: dict = {
        "resume_after_kill": {
            **{key: summary(runs) for key, runs in by_case.items()},
            "target_s": TARGET_S,
        }
    }
    for name, look in (("resume_after_kill_s", LOOK_S), ("resume_after_kill_key_at_once_s", 0.0)):
        runs = by_case.get(setting("answered", look))
        if runs:
            waits = [r.new.after_s for r in runs if r.new]
            # a run that saw no new query has no figure: None, not a smaller max
            out[name] = round(max(waits), 3) if len(waits) == len(runs) else None
    return out


def row(key: str, s: dict) -> str:
    """A Markdown table row for one setting's summary."""
    runs = s["runs"]
    case, look = runs[0]["case"], runs[0]["look_s"]
    fmt = lambda d: "-" if d["p50"] is None else f"{d['p50']:.2f} / {d['max']:.2f}"  # noqa: E731
    shown = ", ".join(
        "-"
        if not r["first"]
        else f"seq {r['first']['seq']}"
        + (" (the one shown at the kill)" if r["first"]["query_id"] == r["killed_query"] else "")
        for r in runs
    )
    recovered = f"{len(runs) - s['reloaded']} of {len(runs)}"
    own = sum(r["page_reloads"] for r in runs)
    if own:
        recovered += f" (the page reloaded itself {own}x)"
    kept = sum(r["answers_stored"] for r in runs)
    return (
        f"| {CASES[case]} | {look:g} | {len(runs)} | {fmt(s['restart_s'])} | {fmt(s['contact_s'])} "
        f"| {fmt(s['first_query_s'])} | {shown} | **{fmt(s['new_query_s'])}** | {recovered} "
        f"| {kept} stored, {s['answers_lost']} lost | {fmt(s['load_average_1min'])} |"
    )


HEADER = [
    "| case | look (s) | runs | new process start -> server answers p50 / max (s) "
    "| -> page's first reply from it p50 / max (s) "
    "| -> first query playing p50 / max (s) | first query after the restart "
    "| -> first new query playing p50 / max (s) | page recovered by itself "
    "| answers | load p50 / max |",
    "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
]
NOTES = [
    "**Reading the resume rows** (`bench/resume_wait.py`). Times run from the clock read"
    " just before the new `dualguide serve` process starts to the page showing a query"
    " whose clip plays (`Date.now()` in the page); the first query is the first the page"
    " draws from the new server's state, which in the shown case is the query shown at the"
    " kill, shown again; a new query has a seq greater than any the page showed before the"
    " kill. The page's first reply from the new server (a state poll's or the push"
    " stream's, timed by Playwright) is when the page could first have known the server is"
    " back. Every process of the killed server's group (web process, fork server, trial"
    " workers) was gone before the restart unless the run says otherwise, and every answer"
    " the page had back as stored was in the database after it. `resume_after_kill_s` in"
    " `bench/results.json` is the answered case's largest wait for a new query with each"
    " query looked at for 1.5 s (target <= 3 s); `resume_after_kill_key_at_once_s` the"
    " same with each key pressed the moment its clip plays. The new query is there at once"
    " when the killed worker's look-ahead had left it on disk before the answer"
    " (`app/services/next_query.py`: the answer's request stores it, in the old process or"
    " the new one); otherwise it waits for the new server's fork server, a worker, its"
    " learner and its replay from the checkpoint.",
]


def main() -> None:
    """Run the cases, print the table, store the figures."""
    from rich.console import Console
    from rich.progress import Progress

    from bench.host_speed import once

    args = parse_args()
    cases = args.only or list(CASES)
    settings = [(case, look) for look in args.look_s for case in cases]
    by_case: dict[str, list[Run]] = {setting(c, look): [] for c, look in settings}
    console = Console()
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task("kill and restart", total=len(settings) * args.repeat)
        for i in range(args.repeat):
            for case, look in settings:
                key = setting(case, look)
                progress.update(task, description=f"{key}, run {i + 1} of {args.repeat}")
                run = asyncio.run(one_run(case, args, progress.console.print, look))
                by_case[key].append(run)
                progress.console.print(_line(run))
                progress.advance(task)
    figures = results(by_case)
    rows = [row(key, figures["resume_after_kill"][key]) for key in by_case]
    speed = once()
    console.print("\n".join(HEADER + rows), soft_wrap=True)
    console.print(
        f"resume_after_kill_s = {figures.get('resume_after_kill_s')} (target <= {TARGET_S} s), "
        f"key at once {figures.get('resume_after_kill_key_at_once_s')}; "
        f"host speed workload {speed['workload_s']} s at load {speed['load_average_1min']}",
        soft_wrap=True,
    )
    if not args.no_write:
        from bench.report import update_results, write_rows

        update_results(figures)
        command = "nice -n 5 .venv/bin/python -m bench.resume_wait"
        if args.repeat != 3:
            command += f" --repeat {args.repeat}"
        title = f"\n**Resume after a server kill** (`{command}`)\n"
        write_rows("resume_wait", [title, *HEADER, *rows], notes=NOTES)


def _line(run: Run) -> str:
    """One run in a line of progress output."""
    first = "-" if not run.first else f"{run.first.after_s:.2f} s (seq {run.first.seq})"
    new = "-" if not run.new else f"{run.new.after_s:.2f} s (seq {run.new.seq})"
    extra = [
        "THE PAGE DID NOT RECOVER BY ITSELF: the bench reloaded it" * run.reloaded,
        f"page reloaded itself {run.page_reloads}x" * bool(run.page_reloads),
        f"{len(run.answers_lost)} ANSWERS LOST" * bool(run.answers_lost),
        f"{run.survivors} processes survived the kill" * bool(run.survivors),
        "next query already shown at the kill" * run.next_shown_at_kill,
        run.note,
    ]
    up = "-" if run.restart_s is None else f"{run.restart_s:.2f} s"
    contact = "-" if run.contact_s is None else f"{run.contact_s:.2f} s ({run.contact})"
    return (
        f"  {run.case}: server up {up}, first reply {contact}, first query {first}, "
        f"new query {new}, "
        f"{run.answers_stored} answers stored" + "".join(f"; {e}" for e in extra if e)
    )


if __name__ == "__main__":
    main()

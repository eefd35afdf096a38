"""CPU seconds used by process trees, from ``/proc`` (Linux; no extra package).

A tree's CPU is the sum, over its live processes, of their own user + system time and
their waited-for children's (``cutime`` + ``cstime``): a child that has exited and been
reaped is counted once, in its parent's children times (a trial worker in its fork
server's). Take a snapshot before and after what is measured, and subtract; the tree's
root must be alive at both.
"""

from __future__ import annotations

import os
from pathlib import Path

TICK = os.sysconf("SC_CLK_TCK")


def _stat(pid: int, own: bool = False) -> tuple[int, float] | None:
    """(parent pid, CPU seconds of the process and its reaped children), or None if gone;
    ``own``: of the process alone."""
    try:
        raw = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    # the command name (field 2) may hold spaces and parentheses: split after its last ')'
    fields = raw[raw.rindex(")") + 2 :].split()
    ppid = int(fields[1])
    utime, stime, cutime, cstime = (int(x) for x in fields[11:15])
    return ppid, (utime + stime + (0 if own else cutime + cstime)) / TICK


def processes() -> dict[int, tuple[int, float]]:
    """Every live process: pid -> (parent pid, CPU seconds as in ``_stat``)."""
    out = {}
    for entry in os.scandir("/proc"):
        if entry.name.isdigit():
            stat = _stat(int(entry.name))
            if stat is not None:
                out[int(entry.name)] = stat
    return out


def tree(root: int, table: dict[int, tuple[int, float]]) -> set[int]:
    """``root`` and its live descendants in ``table``."""
    children: dict[int, list[int]] = {}
    for pid, (ppid, _) in table.items():
        children.setdefault(ppid, []).append(pid)
    found, todo = set(), [root]
    while todo:
        pid = todo.pop()
        if pid in table and pid not in found:
            found.add(pid)
            todo.extend(children.get(pid, []))
    return found


def cpu_of(pids: set[int], table: dict[int, tuple[int, float]]) -> float:
    """CPU seconds of ``pids`` (with their reaped children)."""
    return sum(table[p][1] for p in pids if p in table)


def machine_busy_s() -> float:
    """CPU seconds all cores have spent not idle since boot (``/proc/stat``)."""
    fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    values = [int(x) for x in fields]
    idle = values[3] + (values[4] if len(values) > 4 else 0)  # idle + iowait
    # guest time is already counted in user / nice
    return (sum(values[:8]) - idle) / TICK


class Split:
    """CPU seconds used between ``start()`` and ``stop()``: the server's tree (server, fork
    server, trial workers) and its web process alone, the rest of this process's tree
    (Playwright's driver and Chromium), and everything else on the machine."""

    def __init__(self, server_pid: int) -> None:
        self.server_pid = server_pid
        self.me = os.getpid()

    def _snapshot(self) -> tuple[float, float, float, float]:
        table = processes()
        server = tree(self.server_pid, table)
        mine = tree(self.me, table) - server - {self.me}
        web = _stat(self.server_pid, own=True)
        return (
            cpu_of(server, table),
            web[1] if web else 0.0,
            cpu_of(mine, table),
            machine_busy_s(),
        )

    def start(self) -> None:
        self._t0 = os.times().elapsed
        self._s0 = self._snapshot()

    def stop(self) -> dict[str, float]:
        s1 = self._snapshot()
        server, web, browser, busy = (b - a for a, b in zip(self._s0, s1, strict=True))
        wall = os.times().elapsed - self._t0
        return {
            "wall_s": round(wall, 2),
            "server_cpu_s": round(server, 2),
            "web_cpu_s": round(web, 2),  # the web process alone (the rest: fork server, workers)
            "browser_cpu_s": round(browser, 2),
            "other_cpu_s": round(max(0.0, busy - server - browser), 2),
            "cores": os.cpu_count() or 1,
        }

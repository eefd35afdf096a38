"""The browser bench's CPU accounting (bench/proc_cpu.py) on real processes.

A subprocess waits for "go", forks two children that each burn 0.5 s of CPU (counted by
their own CPU clock, so a busy machine only makes it take longer), reaps them and says
"done". The split taken around that must give its tree the children's CPU (reaped
children are counted in their parent's times) and the parent itself almost none.
"""

from __future__ import annotations

import subprocess
import sys

from bench.proc_cpu import Split

BURNER = """
import os, sys
sys.stdin.readline()
for _ in range(2):
    if os.fork() == 0:
        while os.times().user < 0.5:  # checked rarely: the loop itself makes no syscall
            for _ in range(100_000):
                pass
        os._exit(0)
for _ in range(2):
    os.wait()
print("done", flush=True)
sys.stdin.readline()
"""


def test_a_tree_is_charged_its_reaped_childrens_cpu() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-c", BURNER], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        split = Split(proc.pid)
        split.start()
        proc.stdin.write("go\n")
        proc.stdin.flush()
        assert proc.stdout.readline().strip() == "done"
        got = split.stop()
    finally:
        proc.stdin.close()
        proc.wait(timeout=30)
    # two children x 0.5 s of user time each (plus a little system time), clock ticks
    assert 0.95 <= got["server_cpu_s"] <= 1.6, got
    assert got["web_cpu_s"] < 0.3, got  # the parent only waited
    assert got["wall_s"] > 0 and got["cores"] >= 1

"""Ray's overhead on a sweep: the same small sweep on the local pool and on a local Ray.

    .venv/bin/python -m bench.ray_sweep [--task reaching-sim] [--algo ef-50,sac] [--seeds 2]
        [--steps 300]

Runs ``dualguide simulate`` twice into fresh folders, ``--workers N`` (N = this machine's
cores) and ``--ray`` (a local Ray with as many CPUs, one per run), each in a private
network namespace (Ray listens on loopback only; the pool run is wrapped the same way so
the two differ only in the runner), and prints the wall times, their ratio (pool / Ray:
1.0 = no overhead, the target is >= 0.9) and the load average before and after.
Run it when the machine is otherwise quiet (``uptime``).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from sim.catalog import REACHING_SIM  # noqa: E402
from tests.netns import CLI, run_in_netns  # noqa: E402


def timed(args: list[str], cwd: Path) -> float:
    """Wall seconds of ``dualguide ARGS`` in a private network namespace."""
    started = time.perf_counter()
    done = run_in_netns([*CLI, *args], cwd=cwd, timeout=3600)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed:\n{done.stderr[-3000:]}")
    return time.perf_counter() - started


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default=REACHING_SIM.name)
    parser.add_argument("--algo", default="ef-50,sac")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args(argv)
    cores = os.cpu_count() or 1
    sweep = ["simulate", "--task", args.task, "--algo", args.algo, "--seeds", str(args.seeds)]
    sweep += ["--steps", str(args.steps), "--eval-episodes", "2"]
    before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="dualguide-raysweep-") as tmp:
        pool_s = timed([*sweep, "--workers", str(cores), "--out", "pool"], Path(tmp))
        ray_s = timed([*sweep, "--ray", "local", "--out", "ray"], Path(tmp))
    after = os.getloadavg()
    runs = len(args.algo.split(",")) * args.seeds
    print(
        f"{args.task} {args.algo} x {args.seeds} seeds x {args.steps} steps ({runs} runs, "
        f"{cores} cores): pool {pool_s:.1f} s, Ray {ray_s:.1f} s, pool/Ray {pool_s / ray_s:.2f}; "
        f"load average before {before[0]:.2f}, after {after[0]:.2f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

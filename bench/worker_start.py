"""Where a trial worker's first query goes: imports, learner, renderer, first frames, first query.

    nice -n 5 .venv/bin/python -m bench.worker_start [--task reaching-sim] [--guidance evaluative] [--algo ef-50]

Runs in one process what a trial worker does before its first query is on screen, timing
each part: the fork server's imports (``app.workers.preload``), building the trial
learner (``app.workers.learners.build``: the task's env, the learner; a preference trial's
pool), the clip renderer (a second env and its off-screen context), its first five frames,
and the learner's run up to its first query (stopped there). No server, no database.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from sim.catalog import REACHING_SIM  # noqa: E402


class FirstQuery(Exception):
    """Raised by the teacher at the first query (stops the learner there)."""


class StopAtFirst:
    """A teacher that stops the learner at its first query."""

    asked = 0

    def evaluate(self, query):  # noqa: ANN001, ANN201
        raise FirstQuery(f"evaluative query at step {query.step}")

    def compare(self, a, b):  # noqa: ANN001, ANN201
        raise FirstQuery("preference query")


def main() -> None:
    """Time the parts and print them."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default=REACHING_SIM.name)
    parser.add_argument("--guidance", default="evaluative")
    parser.add_argument("--algo", default="ef-50")
    parser.add_argument("--budget", type=int, default=30)
    args = parser.parse_args()
    began = time.perf_counter()
    import app.workers.preload  # noqa: F401 (what the fork server imports)

    marks = [("imports (fork server preload)", time.perf_counter() - began)]
    from app import guidance
    from app.contracts.spec import TrialSpec
    from app.workers import learners

    kind = guidance.get(args.guidance)
    spec = TrialSpec(
        task=args.task,
        guidance=args.guidance,
        algo=args.algo,
        budget=args.budget,
        seed=1,
        checkpoint_dir=Path(tempfile.mkdtemp(prefix="dg-worker-start-")),
        params=kind.params(args.task, args.algo, None),
    )
    t = time.perf_counter()
    trial = learners.build(spec, StopAtFirst())
    marks.append(("build the learner", time.perf_counter() - t))
    t = time.perf_counter()
    renderer = learners.renderer(spec)
    marks.append(("clip renderer", time.perf_counter() - t))
    t = time.perf_counter()
    renderer.frames([renderer.env.snapshot()] * 5)
    marks.append(("first 5 frames", time.perf_counter() - t))
    t = time.perf_counter()
    what = "no query"
    try:
        trial.run(lambda info: None)
    except FirstQuery as stop:
        what = str(stop)
    marks.append((f"run to the first query ({what})", time.perf_counter() - t))
    for name, seconds in marks:
        print(f"{name:55s} {seconds:6.2f} s")


if __name__ == "__main__":
    main()

"""Clip production: real-time factor of render + encode, per task, as the study server makes clips.

    nice -n 5 .venv/bin/python bench/clips.py [--frames 25] [--repeats 3]

The worker's own path: snapshots of ``--frames`` consecutive decisions are captured from
a random-policy rollout (not timed: the learner steps anyway), then timed: the worker's
renderer (``app.workers.learners.SimClipRenderer``: one kept env and off-screen renderer
per task, restoring each snapshot and rendering it) plus the worker's clip writer
(``app.workers.clips.write_clip``: H.264 MP4 via ``sim.clips.encode_mp4``, written
atomically). Real-time factor = clip play time (frames / decision_hz) / production time;
>= 1 means clips are made faster than they play. The first clip of each task (GL
context creation) is excluded, as a worker's renderer is kept warm for the trial.

Next to it, ``bench/sim.py``'s ``clip_production`` (roll + render + encode, sim's own
figure) is reused at the task's fps so the two can be compared in one run.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from sim.catalog import TASK_NAMES  # noqa: E402

TASKS = TASK_NAMES


def _sim_bench():  # noqa: ANN202 (bench/sim.py as a module; named like the package)
    spec = importlib.util.spec_from_file_location("bench_sim", ROOT / "bench" / "sim.py")
    module = importlib.util.module_from_spec(spec)
    saved = list(sys.path)
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path[:] = saved
    return module


def snapshots(task: str, frames: int, seed: int = 0) -> list:
    """``frames`` consecutive snapshots of a random-policy rollout of ``task``."""
    import sim

    env = sim.make(task)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [env.snapshot()]
    while len(out) < frames:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        out.append(env.snapshot())
        if terminated or truncated:
            env.reset()
    env.close()
    return out


def worker_clip_factor(task: str, frames: int, repeats: int) -> dict:
    """Render + encode ``frames`` snapshots with the worker's renderer; timings and factor."""
    from app.workers.clips import write_clip
    from app.workers.learners import SimClipRenderer

    snaps = snapshots(task, frames)
    renderer = SimClipRenderer(task)
    times, render_times = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats + 1):
            began = time.perf_counter()
            images = renderer.frames(snaps)
            rendered = time.perf_counter()
            write_clip(images, Path(tmp) / f"{i}.mp4", renderer.fps)
            done = time.perf_counter()
            if i:  # the first one warms the GL context up
                times.append(done - began)
                render_times.append(rendered - began)
    took = statistics.median(times)
    play = frames / renderer.fps
    return {
        "fps": renderer.fps,
        "frames": frames,
        "production_s": took,
        "render_s": statistics.median(render_times),
        "play_s": play,
        "real_time_factor": play / took,
    }


def main(argv: list[str] | None = None) -> int:
    """Measure every task, print and record the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=25, help="frames per clip (server default)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--tasks", nargs="*", default=list(TASKS))
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args(argv)
    results, sim_results = {}, {}
    sim_bench = _sim_bench()
    import sim

    for task in args.tasks:
        results[task] = worker_clip_factor(task, args.frames, args.repeats)
        env = sim.make(task)
        sim_results[task] = sim_bench.clip_production(env, args.frames - 1, env.decision_hz)
        env.close()
        r, s = results[task], sim_results[task]
        print(
            f"{task}: {r['frames']} frames at {r['fps']:.0f} fps ({r['play_s']:.2f} s of play): "
            f"render {r['render_s']:.2f} s + encode = {r['production_s']:.2f} s -> "
            f"{r['real_time_factor']:.2f}x real time  (bench/sim.py roll+render+encode: "
            f"{s['real_time_factor']:.2f}x)",
            flush=True,
        )
    if args.no_write:
        return 0
    from bench.report import machine, update_results, write_rows

    update_results(
        {
            "clip_realtime_factor": {
                t: round(r["real_time_factor"], 2) for t, r in results.items()
            },
            "clip_sim_roll_realtime_factor": {
                t: round(r["real_time_factor"], 2) for t, r in sim_results.items()
            },
        }
    )
    rows = []
    for task, r in results.items():
        rows.append(
            f"| Clip production, {task} ({r['frames']} frames at {r['fps']:.0f} fps = "
            f"{r['play_s']:.2f} s of play, 320x240, worker's kept renderer + H.264) | real-time "
            f"factor (play / (render + encode)) | **{r['real_time_factor']:.2f}x** (render "
            f"{r['render_s']:.2f} s, total {r['production_s']:.2f} s; bench/sim.py roll+render+"
            f"encode {sim_results[task]['real_time_factor']:.2f}x) | >= 2x | "
            f"{'meets' if r['real_time_factor'] >= 2 else 'misses'} | `nice -n 5 .venv/bin/python "
            f"bench/clips.py` | {machine()} |"
        )
    write_rows("clips", rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())

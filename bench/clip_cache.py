"""Drawing a task's preference clip cache: each moment's frame drawn once, against each clip
drawn on its own.

    nice -n 5 .venv/bin/python -m bench.clip_cache [--task reaching-sim] [--trajectories 12]

(``-m``: run as a module, ``bench/learners.py`` would shadow the ``learners`` package.)

The clips are those ``dualguide prepare-clips`` draws (``app.workers.prepare_clips``: every
candidate of DRPL, DRPL-SS and full_trajectory on the task's shipped pool, the server's
25-frame clips), those of the pool's first ``--trajectories`` trajectories, so both ways
draw the same clips in one run. Timed, each into its own empty cache:

- **each clip on its own**: every clip's moments restored and rendered, then encoded (the
  way the cache was drawn before its frames were shared);
- **frames shared**: ``prepare_clips.draw_clips``, one trajectory's clips after another,
  each moment rendered once for every clip that shows it.

Both use the worker's renderer (``SimClipRenderer``) and clip writer; the renderer's first
frames (its GL context) are drawn before the clock starts. The two caches' files are
compared byte for byte (the same frames encode to the same H.264). The whole cache's
drawing time is the per-clip time of each way times the task's number of candidate clips.
Figures go to ``bench/results.json`` (``clip_cache_build``) and a table in BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def each_on_its_own(renderer, cache, clips) -> None:  # noqa: ANN001
    """Every clip not cached yet drawn from its own moments (the baseline)."""
    from app.workers.clips import write_clip

    with tempfile.TemporaryDirectory(prefix="dg-bench-clips-") as tmp:
        for _traj, _start, moments in clips:
            if cache.has(moments):
                continue
            path = Path(tmp) / "clip.mp4"
            write_clip(renderer.frames(moments), path, renderer.fps)
            cache.store(moments, path)


def measure(task: str, trajectories: int, max_frames: int = 25) -> dict:
    """Both ways on the clips of ``task``'s first ``trajectories`` trajectories."""
    from app.workers.clip_cache import ClipCache
    from app.workers.learners import SimClipRenderer
    from app.workers.prepare_clips import clips_to_draw, draw_clips

    every = clips_to_draw(task, max_frames=max_frames)
    clips = [c for c in every if c[0] < trajectories]
    renderer = SimClipRenderer(task)
    renderer.frames(clips[0][2][:2])  # the GL context and first frames, not timed
    moments = {(traj, start + i) for traj, start, ms in clips for i in range(len(ms))}
    out = {"task": task, "clips": len(clips), "all_clips": len(every)}
    out["frames"] = sum(len(ms) for _t, _s, ms in clips)
    out["moments"] = len(moments)
    with tempfile.TemporaryDirectory(prefix="dg-bench-cache-") as tmp:
        caches = {}
        for way in ("each clip on its own", "frames shared"):
            cache = ClipCache(Path(tmp) / way.replace(" ", "-"), renderer.clip_cache_salt)
            began = time.perf_counter()
            if way == "frames shared":
                counts = draw_clips(renderer, cache, clips)
                assert counts["drawn"] + counts["cached"] == len(clips), counts
            else:
                each_on_its_own(renderer, cache, clips)
            took = time.perf_counter() - began
            caches[way] = cache
            out[way] = {
                "s": round(took, 2),
                "s_per_clip": round(took / len(clips), 4),
                "whole_cache_min": round(took / len(clips) * len(every) / 60, 1),
            }
        base, shared = caches.values()
        same = sum(
            base.path(base.key(ms)).read_bytes() == shared.path(shared.key(ms)).read_bytes()
            for _t, _s, ms in clips
        )
    out["same_bytes"] = same
    out["speed_up"] = round(out["each clip on its own"]["s"] / out["frames shared"]["s"], 2)
    out["load_average_1min"] = round(os.getloadavg()[0], 2)
    return out


def row(r: dict) -> str:
    """A Markdown table row."""
    a, b = r["each clip on its own"], r["frames shared"]
    return (
        f"| {r['task']} | {r['clips']} of {r['all_clips']} | {r['frames']} / {r['moments']} | "
        f"{a['s']:.1f} ({a['s_per_clip']:.3f}) | {b['s']:.1f} ({b['s_per_clip']:.3f}) | "
        f"**{r['speed_up']:.2f}x** | {a['whole_cache_min']:.1f} / {b['whole_cache_min']:.1f} | "
        f"{r['same_bytes']} of {r['clips']} | {r['load_average_1min']:.1f} |"
    )


HEADER = [
    "\n**Drawing the preference clip cache** (`nice -n 5 .venv/bin/python -m bench.clip_cache`)",
    "",
    "| task | clips drawn (of the task's) | frames shown / moments drawn | each clip on its "
    "own: s (s per clip) | frames shared: s (s per clip) | speed-up | whole cache, "
    "minutes: own / shared | same bytes | load |",
    "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--task", action="append", help="default: reaching-sim, placing-sim, lunar-lander"
    )
    parser.add_argument("--trajectories", type=int, default=12)
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args()
    results = []
    for task in args.task or ["reaching-sim", "placing-sim", "lunar-lander"]:
        r = measure(task, args.trajectories)
        print(row(r), flush=True)
        results.append(r)
    if args.no_write:
        return
    from bench.report import update_results, write_rows

    update_results({"clip_cache_build": {r["task"]: r for r in results}})
    write_rows("clip_cache", [*HEADER, *(row(r) for r in results)])


if __name__ == "__main__":
    main()

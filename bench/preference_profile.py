"""Where a preference participant's wait goes: belief update, DRPL choice, drawing, encoding.

    nice -n 5 .venv/bin/python bench/preference_profile.py

The work a worker does between a preference answer and the next query's clips, in one
process, without the server: the real DRPL learner on the bench's Reaching-Sim pool
(``--pool`` trajectories, ``--queries`` queries, oracle answers), the worker's clip
renderer (``app.workers.learners.SimClipRenderer``, one kept off-screen renderer, no
frame cache: every frame of both clips drawn) and H.264 encoding
(``app.workers.clips.write_clip``). Per answer: the MH belief update (APReL's sampler:
burn-in 200, 100 samples thinned by 20), DRPL's query choice (expected information gain
over 2000 candidate pairs), drawing the two clips' frames and encoding them. The first
query's drawing (the renderer's warm-up) is reported apart.
"""

from __future__ import annotations

import argparse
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

from bench.quantiles import percentile  # noqa: E402
from sim.catalog import REACHING_SIM  # noqa: E402

TASK = REACHING_SIM.name


def profile(queries: int, pool: int, max_frames: int = 25) -> dict:
    """Time each part of the answer-to-next-clip work; seconds per answer."""
    from app.workers.clips import write_clip
    from app.workers.learners import SimClipRenderer
    from learners.preference import PreferenceLearner, PreferenceOracle, preset, true_theta
    from learners.preference.data_types import Preference, PreferenceQuery

    config = preset(TASK).with_(queries=queries, pool_size=pool)
    oracle = PreferenceOracle(true_theta(TASK))
    learner = PreferenceLearner(TASK, "drpl", oracle, config, seed=1)
    renderer = SimClipRenderer(TASK)
    parts: dict[str, list[float]] = {"update": [], "select": [], "render": [], "encode": []}
    frames_per_answer: list[int] = []
    warmup, last_update = 0.0, 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(queries):
            t0 = time.perf_counter()
            key_a, key_b = learner.strategy.select(k, learner.belief, learner.rng)
            t1 = time.perf_counter()
            seg_a = learner.pool.segment(*key_a, query=k, method="drpl", side=0)
            seg_b = learner.pool.segment(*key_b, query=k, method="drpl", side=1)
            frames = [renderer.frames(list(s.snapshots)[-max_frames:]) for s in (seg_a, seg_b)]
            t2 = time.perf_counter()
            for which, f in zip("ab", frames, strict=True):
                write_clip(f, Path(tmp) / f"{k}-{which}.mp4", renderer.fps)
            t3 = time.perf_counter()
            answer = oracle.compare(seg_a, seg_b)
            t4 = time.perf_counter()
            query = PreferenceQuery(key_a, key_b, seg_a.features, seg_b.features)
            learner.belief.update(Preference(query, answer))
            t5 = time.perf_counter()
            if k == 0:  # the first query follows no answer
                warmup, last_update = t2 - t1, t5 - t4
                continue
            parts["update"].append(last_update)  # learning the previous answer
            last_update = t5 - t4
            parts["select"].append(t1 - t0)
            parts["render"].append(t2 - t1)
            parts["encode"].append(t3 - t2)
            frames_per_answer.append(sum(map(len, frames)))
    total = [sum(v) for v in zip(*parts.values(), strict=True)]
    out = {
        name: {"mean_s": statistics.fmean(v), "p95_s": percentile(v, 0.95)}
        for name, v in parts.items()
    }
    out["total"] = {"mean_s": statistics.fmean(total), "p95_s": percentile(total, 0.95)}
    out["frames_mean"] = statistics.fmean(frames_per_answer)
    out["render_per_frame_s"] = sum(parts["render"]) / sum(frames_per_answer)
    out["first_render_s"] = warmup
    out["answers"] = len(total)
    out["queries"], out["pool"] = queries, pool
    return out


def main(argv: list[str] | None = None) -> int:
    """Profile, print and record (``participant_wait_profile`` in bench/results.json)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--queries", type=int, default=21)
    parser.add_argument("--pool", type=int, default=10)
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args(argv)
    r = profile(args.queries, args.pool)
    for name in ("update", "select", "render", "encode", "total"):
        print(f"{name:7s} mean {r[name]['mean_s']:.3f} s  p95 {r[name]['p95_s']:.3f} s")
    print(
        f"{r['frames_mean']:.1f} frames per answer, {1000 * r['render_per_frame_s']:.0f} ms per "
        f"frame; first query's drawing {r['first_render_s']:.2f} s (renderer warm-up)"
    )
    if not args.no_write:
        from bench.report import machine, update_results, write_rows

        update_results({"participant_wait_profile": r})
        parts = ", ".join(
            f"{n} {r[n]['mean_s']:.3f} s (p95 {r[n]['p95_s']:.3f})"
            for n in ("update", "select", "render", "encode")
        )
        row = (
            f"| Preference wait profile: one worker's work from an answer to the next clips "
            f"(DRPL, Reaching-Sim, pool {r['pool']}, {r['answers']} answers, no frame cache, "
            f"no server) | seconds per answer, mean (p95) | {parts}; **total "
            f"{r['total']['mean_s']:.3f} s (p95 {r['total']['p95_s']:.3f})**; "
            f"{r['frames_mean']:.1f} frames at {1000 * r['render_per_frame_s']:.0f} ms | "
            f"(diagnosis) | - | `nice -n 5 .venv/bin/python bench/preference_profile.py` | "
            f"{machine()} |"
        )
        write_rows("participant_wait_profile", [row])
    return 0


if __name__ == "__main__":
    sys.exit(main())

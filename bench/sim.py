"""Benchmark of the simulated tasks: env steps/s, render frames/s, clip real-time factor.

For each task (``sim.TASK_NAMES``), in one run, on one machine:

- env steps/s under a random policy (resets included), and for the robosuite tasks the
  same task under robosuite's stock settings (2 ms physics, OSC update every substep,
  kp 150) as the baseline: the ratio is our speed-up;
- render frames/s at 320x240 from the env's one kept renderer, against a renderer with
  MuJoCo's defaults (4x multisampling, shadows, reflections, full-detail meshes) as the
  baseline;
- clip production: roll ``--clip-steps`` decisions, render each, encode H.264 (PyAV);
  the real-time factor is clip play time / production time, at the task's own fps
  (its decision rate: a real-time clip) and at 10 fps (DESIGN.md's target: >= 2x);
- clip from snapshots: the same clip rendered from stored ``snapshot()`` moments (the
  study server's path: the learner has already stepped), at 10 fps.

    .venv/bin/python bench/sim.py [--steps 200] [--clip-steps 20] [--json out.json]
    .venv/bin/python bench/sim.py --docs   # also (re)writes docs/<task>.png (640x480)
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
# This file is named like the package it measures: keep its folder off the import path.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

import numpy as np  # noqa: E402

import sim  # noqa: E402
from sim.catalog import PLACING_SIM, REACHING_SIM, task  # noqa: E402
from sim.clips import encode_mp4  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SIZE = (320, 240)
ROUNDS = 3
"""Each figure is the best of this many rounds: the machine is shared, and other work only
ever slows a round down (the ``timeit`` convention)."""


def best_of(measure, rounds: int = ROUNDS):
    """The round with the highest throughput / real-time factor."""
    results = [measure() for _ in range(rounds)]
    if isinstance(results[0], dict):
        return max(results, key=lambda r: r["real_time_factor"])
    return max(results)


def steps_per_second(env: sim.TaskEnv, steps: int, seed: int = 0) -> float:
    env.reset(seed=seed)
    env.action_space.seed(seed)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def frames_per_second(render, frames: int) -> float:
    render()  # the first frame creates the GL context
    start = time.perf_counter()
    for _ in range(frames):
        render()
    return frames / (time.perf_counter() - start)


def _encode_and_time(frames: list, fps: float, start: float) -> dict[str, float]:
    """Encode ``frames`` as an MP4 and time everything since ``start`` against play time."""
    with tempfile.TemporaryDirectory() as tmp:
        encode_mp4(frames, Path(tmp) / "clip.mp4", fps=fps)
    took = time.perf_counter() - start
    plays = len(frames) / fps
    return {
        "fps": fps,
        "frames": len(frames),
        "production_s": took,
        "play_s": plays,
        "real_time_factor": plays / took,
    }


def _random_moments(env: sim.TaskEnv, steps: int, take: Callable[[sim.TaskEnv], object]) -> list:
    """``take(env)`` now and after each of ``steps`` random actions (an episode that ends
    starts again)."""
    out = [take(env)]
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        out.append(take(env))
        if terminated or truncated:
            env.reset()
    return out


def clip_production(env: sim.TaskEnv, steps: int, fps: float, seed: int = 0) -> dict[str, float]:
    """Time to roll + render + encode a clip of ``steps`` decisions, against its play time."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    env.render()  # GL context up, as in a running study
    start = time.perf_counter()
    frames = _random_moments(env, steps, lambda e: e.render())
    return _encode_and_time(frames, fps, start)


def clip_from_snapshots(env: sim.TaskEnv, steps: int, fps: float, seed: int = 0) -> dict:
    """The study server's path: the learner already stepped; render stored moments + encode."""
    from sim.clips import render_snapshots

    env.reset(seed=seed)
    env.action_space.seed(seed)
    snaps = _random_moments(env, steps, lambda e: e.snapshot())
    env.render()
    start = time.perf_counter()
    frames = render_snapshots(env, snaps)
    return _encode_and_time(frames, fps, start)


def stock_env(name: str) -> sim.TaskEnv:
    """The same task under robosuite's stock settings: the baseline of our speed-up."""
    from sim._robosuite import ROBOSUITE_STOCK_PHYSICS

    return sim.make(name, render_size=SIZE, physics=ROBOSUITE_STOCK_PHYSICS)


def default_renderer_fps(env: sim.TaskEnv, frames: int) -> float:
    """A ``mujoco.Renderer`` with MuJoCo's defaults (4x MSAA, shadows, full meshes)."""
    import mujoco

    model = env._model
    model.vis.quality.offsamples = 4
    renderer = mujoco.Renderer(model, height=SIZE[1], width=SIZE[0])
    camera = mujoco.MjvCamera()
    camera.lookat[:] = env.camera.lookat
    camera.distance, camera.azimuth = env.camera.distance, env.camera.azimuth
    camera.elevation = env.camera.elevation

    def render():
        renderer.update_scene(env._data, camera=camera)
        return renderer.render()

    try:
        return frames_per_second(render, frames)
    finally:
        renderer.close()


def write_docs_frames() -> None:
    import cv2

    poses = {REACHING_SIM.name: [0.0, -0.24], PLACING_SIM.name: [-0.08, 0.0, 1.12]}
    for name in sim.TASK_NAMES:
        env = sim.make(name, render_size=(640, 480))
        env.reset(seed=2)
        if name in poses:
            env.place(poses[name])
        else:
            for _ in range(40):
                env.step([0.2, 0.0])
        cv2.imwrite(str(ROOT / "docs" / f"{name}.png"), env.render()[:, :, ::-1])
        env.close()


def measure_task(name: str, args: argparse.Namespace) -> dict:
    """All figures of one task (and its baselines)."""
    env = sim.make(name, render_size=SIZE)
    row: dict[str, float | dict] = {}
    print(f"[{name}] env steps/s ...", flush=True)
    row["steps_per_s"] = best_of(lambda: steps_per_second(env, args.steps))
    print(f"[{name}] render ...", flush=True)
    row["render_fps"] = best_of(lambda: frames_per_second(env.render, args.frames))
    print(f"[{name}] clips ...", flush=True)
    row["clip_task_fps"] = best_of(lambda: clip_production(env, args.clip_steps, env.decision_hz))
    row["clip_10fps"] = best_of(lambda: clip_production(env, args.clip_steps, 10.0))
    row["snapshot_clip_10fps"] = best_of(lambda: clip_from_snapshots(env, args.clip_steps, 10.0))
    env.close()
    if not task(name).robosuite:  # the baselines are stock robosuite's
        return row
    print(f"[{name}] baselines (stock robosuite, default renderer) ...", flush=True)
    base = stock_env(name)
    row["steps_per_s_stock_robosuite"] = best_of(
        lambda: steps_per_second(base, max(20, args.steps // 4))
    )
    base.reset(seed=0)
    row["render_fps_default_renderer"] = best_of(lambda: default_renderer_fps(base, args.frames))
    base.task.close()
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100, help="env steps per round")
    parser.add_argument("--frames", type=int, default=20, help="frames per render round")
    parser.add_argument("--clip-steps", type=int, default=20, help="decisions per clip")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here")
    parser.add_argument("--docs", action="store_true", help="also write docs/<task>.png")
    args = parser.parse_args()
    results: dict[str, dict] = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load {os.getloadavg()[0]:.1f}",
    }
    for name in sim.TASK_NAMES:
        results[name] = measure_task(name, args)
        print(json.dumps({name: results[name]}, indent=1), flush=True)
    results["machine"] += f" -> {os.getloadavg()[0]:.1f}"
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    print(markdown(results))
    if args.docs:
        write_docs_frames()


def markdown(results: dict) -> str:
    lines = [
        "| task | env steps/s | stock robosuite steps/s (ratio) | render fps 320x240 | "
        "default renderer fps (ratio) | clip RTF at task fps | clip RTF at 10 fps | "
        "clip from snapshots RTF at 10 fps |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in sim.TASK_NAMES:
        r = results[name]
        stock = r.get("steps_per_s_stock_robosuite")
        dflt = r.get("render_fps_default_renderer")
        ct, c10, sn = r["clip_task_fps"], r["clip_10fps"], r["snapshot_clip_10fps"]
        lines.append(
            f"| {name} | {r['steps_per_s']:.0f} | "
            + (f"{stock:.1f} ({r['steps_per_s'] / stock:.1f}x)" if stock else "-")
            + f" | {r['render_fps']:.0f} | "
            + (f"{dflt:.1f} ({r['render_fps'] / dflt:.1f}x)" if dflt else "-")
            + f" | {ct['real_time_factor']:.2f}x ({ct['frames']} frames at {ct['fps']:g} fps: "
            f"{ct['production_s']:.1f} s for {ct['play_s']:.1f} s) | "
            f"{c10['real_time_factor']:.2f}x ({c10['production_s']:.1f} s for {c10['play_s']:.1f} s) | "
            f"{sn['real_time_factor']:.2f}x ({sn['production_s']:.1f} s for {sn['play_s']:.1f} s) |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()

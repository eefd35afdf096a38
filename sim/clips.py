"""Clips: RGB frames to browser-playable H.264 MP4 (PyAV), and frames of stored moments.

Chromium, Firefox and Safari play H.264 (yuv420p) in MP4; OpenCV's wheels cannot encode
it, PyAV (libx264) can. The moov atom is written first (``movflags=+faststart``) so a
browser starts playing before the whole file has arrived.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from fractions import Fraction
from pathlib import Path
from typing import Any

import av
import numpy as np

from sim.base import TaskEnv


class ClipError(ValueError):
    """Frames that cannot become a clip (none, wrong shape or dtype)."""


def _even(frame: np.ndarray) -> np.ndarray:
    """yuv420p needs even width and height: drop a last odd row/column."""
    h, w = frame.shape[:2]
    return frame[: h - h % 2, : w - w % 2]


def encode_mp4(frames: Iterable[np.ndarray], path: str | Path, fps: float, crf: int = 23) -> Path:
    """Write RGB uint8 frames (H, W, 3) to an H.264 MP4 at ``fps``; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    count = 0
    with av.open(str(path), mode="w", options={"movflags": "+faststart"}) as container:
        stream = None
        for frame in frames:
            if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
                raise ClipError(
                    f"frames must be (H, W, 3) uint8 RGB, got {frame.shape} {frame.dtype}"
                )
            frame = np.ascontiguousarray(_even(frame))
            if stream is None:
                stream = container.add_stream("libx264", rate=Fraction(fps).limit_denominator(1000))
                stream.width, stream.height = frame.shape[1], frame.shape[0]
                stream.pix_fmt = "yuv420p"
                # one thread: on clips this short x264's frame threads cost more than they
                # gain (25 against 33 ms for 25 rendered Reaching-Sim frames of 320x240 on
                # the 2-core machine, median of 30 encodes each)
                stream.options = {
                    "crf": str(crf),
                    "preset": "veryfast",
                    "tune": "animation",
                    "threads": "1",
                }
            elif (frame.shape[1], frame.shape[0]) != (stream.width, stream.height):
                raise ClipError("all frames of a clip must have the same size")
            for packet in stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")):
                container.mux(packet)
            count += 1
        if stream is None:
            raise ClipError("a clip needs at least one frame")
        for packet in stream.encode():
            container.mux(packet)
    return path


def render_snapshots(env: TaskEnv, snapshots: Sequence[Any]) -> list[np.ndarray]:
    """Frames of stored moments (``env.snapshot()`` results): restore each, render it.

    The env's present moment is restored afterwards, so a running episode can go on.
    """
    now = env.snapshot()
    try:
        frames = []
        for snap in snapshots:
            env.restore(snap)
            frames.append(env.render())
        return frames
    finally:
        env.restore(now)


def rollout_frames(
    env: TaskEnv, steps: int, seed: int | None = None, policy: Any = None, progress: Any = None
) -> list[np.ndarray]:
    """Frames of one episode start plus ``steps`` decisions of ``policy`` (random by default).

    ``policy(observation) -> action``; a finished episode is reset and goes on. ``progress``
    is called once per step (e.g. a progress bar's ``update``).
    """
    obs, _ = env.reset(seed=seed)
    if seed is not None:
        env.action_space.seed(seed)
    frames = [env.render()]
    for _ in range(steps):
        action = env.action_space.sample() if policy is None else policy(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        frames.append(env.render())
        if terminated or truncated:
            obs, _ = env.reset()
        if progress is not None:
            progress(1)
    return frames


def clip_of_snapshots(
    env: TaskEnv, snapshots: Sequence[Any], path: str | Path, fps: float | None = None
) -> Path:
    """An MP4 of stored moments, at the task's real-time rate unless ``fps`` is given."""
    return encode_mp4(render_snapshots(env, snapshots), path, fps=fps or env.decision_hz)

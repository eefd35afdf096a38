"""Rendering a pool fragment as a clip (what the study server shows a participant).

Each pooled step carries the environment snapshot taken before its action, so a fragment
is rendered by restoring the snapshots one by one and calling ``env.render()``; the
frames are encoded as H.264 MP4 by ``sim.clips.encode_mp4`` at the task's
``decision_hz`` (real time).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from learners.preference.trajectory import TrajectoryPool


class NotRenderableError(RuntimeError):
    """The pool holds no restorable snapshots for this fragment."""


def render_fragment(env: Any, pool: TrajectoryPool, traj: int, start: int, end: int) -> np.ndarray:
    """Frames [T, H, W, 3] uint8 of steps [start, end) of trajectory ``traj``."""
    from sim.clips import render_snapshots

    snaps = pool.trajectories[traj].snapshots[start:end]
    if len(snaps) == 0:
        raise NotRenderableError(f"fragment {(traj, start, end)} has no snapshots to render")
    return np.stack([np.asarray(f, dtype=np.uint8) for f in render_snapshots(env, snaps)])


def fragment_clip(
    env: Any, pool: TrajectoryPool, traj: int, start: int, end: int, path: Path | str
) -> Path:
    """Render steps [start, end) of trajectory ``traj`` to an H.264 MP4 at ``path`` (real time)."""
    from sim.clips import encode_mp4

    frames = render_fragment(env, pool, traj, start, end)
    return encode_mp4(list(frames), path, fps=float(env.decision_hz))

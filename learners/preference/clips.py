"""Rendering a pool fragment as a clip (what the study server shows a participant).

Each pooled step carries the environment snapshot taken before its action, so a fragment
is rendered by restoring the snapshots one by one and calling ``env.render()``; the
frames are encoded as H.264 MP4 by ``sim.clips.encode_mp4`` when the sim package has it
(PyAV directly otherwise), at the task's ``decision_hz`` (real time).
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
    snaps = pool.trajectories[traj].snapshots[start:end]
    if len(snaps) == 0:
        raise NotRenderableError(f"fragment {(traj, start, end)} has no snapshots to render")
    frames = []
    for snap in snaps:
        try:
            env.restore(snap)
        except NotImplementedError as e:
            raise NotRenderableError(f"this pool's snapshots cannot be restored: {e}") from e
        frames.append(np.asarray(env.render(), dtype=np.uint8))
    return np.stack(frames)


def _encode_with_av(frames: np.ndarray, path: Path, fps: int) -> None:
    import av

    h, w = frames.shape[1] // 2 * 2, frames.shape[2] // 2 * 2
    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264", rate=fps)
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        for f in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(f[:h, :w], format="rgb24")):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)


def fragment_clip(
    env: Any, pool: TrajectoryPool, traj: int, start: int, end: int, path: Path | str
) -> Path:
    """Render steps [start, end) of trajectory ``traj`` to an H.264 MP4 at ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = render_fragment(env, pool, traj, start, end)
    fps = int(getattr(env, "decision_hz", 5))
    try:
        from sim.clips import encode_mp4
    except ImportError:
        _encode_with_av(frames, path, fps)
    else:
        encode_mp4(list(frames), path, fps=fps)
    return path

"""Writing query clips: H.264 MP4 (plays in Chromium, Firefox, Safari), written atomically."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def write_clip(frames: list[np.ndarray], path: Path, fps: float) -> Path:
    """Encode ``frames`` to ``path`` via a temporary file, so a reader never sees half a clip."""
    if not frames:
        frames = [np.zeros((240, 320, 3), dtype=np.uint8)]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.stem}.tmp{path.suffix}")  # keeps .mp4: the muxer needs it
    try:
        from sim.clips import encode_mp4
    except ImportError:  # sim's encoder not available: the same PyAV settings here
        encode_mp4 = _encode_mp4
    encode_mp4(frames, tmp, fps)
    os.replace(tmp, path)
    return path


def _encode_mp4(frames: list[np.ndarray], path: Path, fps: float) -> None:
    """H.264 (yuv420p, faststart) with PyAV."""
    import av

    height, width = frames[0].shape[:2]
    height, width = height - height % 2, width - width % 2
    with av.open(
        str(path), mode="w", format="mp4", options={"movflags": "+faststart"}
    ) as container:
        stream = container.add_stream("libx264", rate=max(1, round(fps)))
        stream.width, stream.height = width, height
        stream.pix_fmt = "yuv420p"
        stream.options = {"preset": "veryfast", "crf": "23", "threads": "1"}
        for frame in frames:
            image = np.ascontiguousarray(frame[:height, :width, :3], dtype=np.uint8)
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)

"""A camera for clips of a real arm: ``cv2.VideoCapture`` with the newest frame kept.

The source is a device index ("0", or an int), a stream URL (MJPEG over HTTP, RTSP ...)
or a video file. A reader thread grabs frames as they come, so ``latest()`` never
returns a stale buffered one; a file is read at its own frame rate and loops, so it
behaves like a live camera (for tests and demos without one). The server renders clips
from these frames, stored with each snapshot: it never opens a second connection to the
robot to draw anything.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import cv2
import numpy as np


class CameraError(RuntimeError):
    """The camera cannot be opened or stopped delivering frames."""


def parse_source(source: int | str) -> int | str:
    """A device index stays an int ("0" -> 0); anything else is a URL or a file path."""
    if isinstance(source, int):
        return source
    s = str(source).strip()
    return int(s) if s.isdigit() else s


class Camera:
    """The newest frame of one video source (see the module doc).

    Parameters:
        source: device index, stream URL or file
        size: (width, height) frames are resized to; None keeps the source's size
        open_timeout: seconds to wait for the first frame
    """

    def __init__(
        self,
        source: int | str,
        size: tuple[int, int] | None = None,
        open_timeout: float = 10.0,
    ) -> None:
        self.source = parse_source(source)
        self.size = size
        self.is_file = isinstance(self.source, str) and Path(self.source).is_file()
        if isinstance(self.source, str) and not self.is_file and "://" not in self.source:
            raise CameraError(
                f"camera source {self.source!r} is neither a device index, a URL nor a file"
            )
        self._cap = cv2.VideoCapture(self.source)
        if not self._cap.isOpened():
            raise CameraError(
                f"cannot open camera {self.source!r}: check the device index / URL / file "
                "(no /dev/video* on this machine? use a stream URL or a file)"
            )
        fps = self._cap.get(cv2.CAP_PROP_FPS) if self.is_file else 0.0
        self._file_period = 1.0 / fps if fps and fps > 0 else (1.0 / 25 if self.is_file else 0.0)
        self._frame: np.ndarray | None = None
        self._stamp = 0.0
        self.frames_read = 0
        self._cond = threading.Condition()
        self._closed = threading.Event()
        self.error: str | None = None
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
        self._thread.start()
        if self.latest(timeout=open_timeout) is None:
            self.close()
            raise CameraError(
                f"camera {self.source!r} opened but sent no frame in {open_timeout} s"
            )

    def _run(self) -> None:
        failures = 0
        while not self._closed.is_set():
            t0 = time.monotonic()
            ok, frame = self._cap.read()
            if not ok:
                if self.is_file:  # loop a file like a camera that keeps running
                    self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
                    failures += 1
                    if failures > 3:
                        self.error = f"file {self.source!r} has no readable frames"
                        return
                    continue
                failures += 1
                if failures > 50:
                    self.error = f"camera {self.source!r} stopped sending frames"
                    return
                time.sleep(0.02)
                continue
            failures = 0
            rgb = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
            if self.size is not None and (rgb.shape[1], rgb.shape[0]) != tuple(self.size):
                rgb = cv2.resize(rgb, tuple(self.size), interpolation=cv2.INTER_AREA)
            with self._cond:
                self._frame, self._stamp = rgb, time.monotonic()
                self.frames_read += 1
                self._cond.notify_all()
            if self._file_period:
                time.sleep(max(0.0, self._file_period - (time.monotonic() - t0)))

    def latest(self, timeout: float = 0.0) -> np.ndarray | None:
        """The newest RGB frame (H, W, 3) uint8, waiting up to ``timeout`` for a first one."""
        with self._cond:
            if self._frame is None and timeout > 0:
                self._cond.wait_for(
                    lambda: self._frame is not None or self._closed.is_set(), timeout=timeout
                )
            return None if self._frame is None else self._frame.copy()

    def next_frame(self, timeout: float = 2.0) -> np.ndarray:
        """A frame newer than the present one (waits for it); raises ``CameraError``."""
        with self._cond:
            seen = self.frames_read
            if not self._cond.wait_for(lambda: self.frames_read > seen, timeout=timeout):
                raise CameraError(
                    self.error or f"camera {self.source!r}: no new frame in {timeout} s"
                )
            return self._frame.copy()

    @property
    def age(self) -> float:
        """Seconds since the newest frame arrived."""
        return time.monotonic() - self._stamp if self._stamp else float("inf")

    def close(self) -> None:
        self._closed.set()
        with self._cond:
            self._cond.notify_all()
        self._thread.join(timeout=3)
        self._cap.release()

    def __enter__(self) -> Camera:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def encode_jpeg(frame: np.ndarray, quality: int = 85) -> bytes:
    """An RGB frame as JPEG bytes (what a snapshot stores)."""
    ok, buf = cv2.imencode(
        ".jpg", cv2.cvtColor(frame, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality]
    )
    if not ok:
        raise CameraError("JPEG encoding failed")
    return buf.tobytes()


def decode_jpeg(data: bytes) -> np.ndarray:
    """JPEG bytes as an RGB frame."""
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise CameraError("not a JPEG image")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

"""Encoded preference clips kept on disk by what they show, for every trial on the machine.

A preference query shows fragments of a fixed pool of trajectories (shipped with the
package, :mod:`learners.preference.shipped`), so the same clip is asked again and again:
by the next query of the same trial, by the next trial, by every participant of every
study on the same task. Drawing and encoding a pair costs about 0.3 s of a core
(BENCHMARKS.md, ``participant_wait_profile``), which the person waits for whenever they
answer before the look-ahead has finished (:mod:`app.workers.look_ahead`). The cache
keeps each encoded clip once, under the SHA-256 of its moments (the snapshots' contents),
the renderer's ``clip_cache_salt`` (task and frame settings) and :data:`VERSION`:

- the web teacher copies a cached clip into the trial's folder instead of drawing it;
- the look-ahead takes a cached clip as ready at once (its pieces draw only what is not
  cached), and every clip either draws is stored for the next asker;
- the worker fills the cache in idle time with the pool's clips (``fill``), when the
  server has a core to spare, after the look-ahead's own work.

Only renderers that declare ``clip_cache_salt`` are cached: a simulated scene is drawn the
same from the same snapshots; a camera's clip of a real arm is not, and has none.
Files are written to a temporary name and renamed, so a crash or a second worker filling
the same entry never leaves a torn clip; a cache entry that cannot be read is drawn again.
The cache lives in ``clips/`` beside the pools (``DUALGUIDE_CACHE``; by default
``~/.cache/dualguide/preference_pools/clips``); deleting it only costs the drawing again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

# bump when a clip's look changes for the same moments (encoder settings, scene)
VERSION = 1


def _feed(digest: Any, value: Any) -> None:
    """Hash a snapshot by what it holds (a pickle is not stable: a pool collected here and
    the same pool loaded from its file pickle differently)."""
    if value is None or isinstance(value, (bool, int, float, str, bytes)):
        digest.update(f"{type(value).__name__}:{value!r};".encode())
    elif isinstance(value, np.ndarray):
        array = np.ascontiguousarray(value)
        digest.update(f"nd:{array.dtype.str}:{array.shape};".encode())
        digest.update(array.tobytes())
    elif isinstance(value, np.generic):
        _feed(digest, value.item())
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        digest.update(f"dc:{type(value).__name__}(".encode())
        for f in dataclasses.fields(value):
            digest.update(f"{f.name}=".encode())
            _feed(digest, getattr(value, f.name))
        digest.update(b")")
    elif isinstance(value, dict):
        digest.update(b"{")
        for k in sorted(value, key=repr):
            _feed(digest, k)
            _feed(digest, value[k])
        digest.update(b"}")
    elif isinstance(value, (list, tuple)):
        digest.update(f"seq:{len(value)}[".encode())
        for item in value:
            _feed(digest, item)
        digest.update(b"]")
    else:
        raise TypeError(f"not read as content: {type(value).__name__}")


def moment_key(snapshot: Any) -> bytes | None:
    """A snapshot's content digest (a renderer with a ``clip_cache_salt`` draws the same
    frame from the same content), or None if it cannot be read as content."""
    digest = hashlib.blake2b(digest_size=16)
    try:
        _feed(digest, snapshot)
    except TypeError:
        return None
    return digest.digest()


def salt_of(renderer: Any) -> str | None:
    """The renderer's cache salt (through render-ahead's wrapper), or None: not cacheable."""
    for candidate in (renderer, getattr(renderer, "inner", None)):
        salt = getattr(candidate, "clip_cache_salt", None)
        if isinstance(salt, str) and salt:
            return salt
    return None


class ClipCache:
    """Encoded clips by content, in ``folder``.

    folder: the cache folder (made on first store).
    salt: what besides the moments decides the picture (task, frame size, fps).
    """

    def __init__(self, folder: Path, salt: str) -> None:
        self.folder = Path(folder)
        self.salt = salt
        self.hits = 0  # clips served from the cache (for the benchmark and tests)
        self.stored = 0

    def key(self, moments: list[Any]) -> str | None:
        """The entry's name for these moments, or None if one cannot be read as content."""
        digest = hashlib.sha256(f"v{VERSION}|{self.salt}|{len(moments)}|".encode())
        try:
            for snap in moments:
                _feed(digest, snap)
        except TypeError:  # a snapshot of a kind not read as content: not cached
            return None
        return digest.hexdigest()

    def path(self, key: str) -> Path:
        return self.folder / key[:2] / f"{key}.mp4"

    def has(self, moments: list[Any]) -> bool:
        key = self.key(moments)
        return key is not None and self.path(key).is_file()

    def copy_to(self, moments: list[Any], dest: Path) -> bool:
        """Put the cached clip of these moments at ``dest``; False if it is not cached."""
        key = self.key(moments)
        if key is None:
            return False
        src = self.path(key)
        if not src.is_file() or src.stat().st_size == 0:
            return False
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = dest.with_name(f".{dest.name}.part")
        try:
            shutil.copyfile(src, tmp)
            os.replace(tmp, dest)
        except OSError:
            tmp.unlink(missing_ok=True)
            return False
        self.hits += 1
        return True

    def store(self, moments: list[Any], clip: Path) -> None:
        """Keep a copy of ``clip`` (just encoded from these moments); errors are ignored."""
        key = self.key(moments)
        if key is None or not clip.is_file():
            return
        target = self.path(key)
        if target.is_file():
            return
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=target.parent, suffix=".part")
            os.close(fd)
            shutil.copyfile(clip, tmp)
            os.replace(tmp, target)
            self.stored += 1
        except OSError:
            try:
                os.unlink(tmp)
            except (OSError, UnboundLocalError):
                pass


def clip_folder(cache_dir: Path | None) -> Path:
    """The clip cache's folder: ``clips/`` in the pool cache (default: the learners')."""
    if cache_dir is None:
        from learners.preference.config import default_cache_dir

        cache_dir = default_cache_dir()
    return Path(cache_dir) / "clips"


def clip_cache_for(renderer: Any, cache_dir: Path | None) -> ClipCache | None:
    """The machine's clip cache for this renderer (None if its clips are not cacheable)."""
    salt = salt_of(renderer)
    if salt is None:
        return None
    return ClipCache(clip_folder(cache_dir), salt)

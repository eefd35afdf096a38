"""The code version a trial ran with: the package version and the git commit (provenance).

Every exported row carries it (``code_version``), and ``dualguide --version`` prints it, so
a figure can be traced to the code that produced it. A built package (wheel) has the commit
it was built from written into it (``app/_build_info.py``, by ``setup.py``); a checkout
without a build (an editable install) reads it once per process with ``git rev-parse``.
A checkout with uncommitted changes gets ``+dirty``; no commit known reads ``unknown``.
"""

from __future__ import annotations

import functools
import hashlib
import subprocess
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def package_version() -> str:
    """The installed ``dualguide`` version (or ``0+unknown`` when not installed)."""
    try:
        return metadata.version("dualguide")
    except metadata.PackageNotFoundError:
        return "0+unknown"


@functools.cache
def git_commit() -> str:
    """The commit the package was built from, else the checkout's (12 hex digits,
    ``+dirty`` if changed), or ``unknown``."""
    try:
        from app._build_info import COMMIT  # written into a wheel at build time
    except ImportError:
        return read_git_commit(ROOT)
    return COMMIT


def _git(root: Path, *args: str) -> str:
    """What ``git -C root ARGS`` prints (stripped); raises if git fails or takes over 5 s."""
    done = subprocess.run(
        ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=5, check=True
    )
    return done.stdout.strip()


def read_git_commit(root: Path) -> str:
    """The commit of the checkout at ``root`` (``+dirty`` if changed), or ``unknown``
    (also when ``root`` is not a checkout's top, e.g. inside another repository)."""
    if not (root / ".git").exists():
        return "unknown"
    try:
        head = _git(root, "rev-parse", "--short=12", "HEAD")
        dirty = _git(root, "status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{head}+dirty" if dirty else head


def code_version() -> str:
    """``<package version>+g<commit>``, e.g. ``0.1.0+g1a2b3c4d5e6f``."""
    return f"{package_version()}+g{git_commit()}"


def sha256_of(path: Path) -> str | None:
    """The SHA-256 of a file (hex), or None if it does not exist."""
    if not path.is_file():
        return None
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def tree_sha256(folder: Path) -> str | None:
    """One SHA-256 over the files of ``folder`` (names and contents, sorted), or None if empty.

    A trial's checkpoint is a folder (the learner's file, its replay side files); files set
    aside as unloadable and temporary files are left out.
    """
    if not folder.is_dir():
        return None
    files = sorted(
        p for p in folder.rglob("*") if p.is_file() and not p.name.endswith((".tmp", ".unloadable"))
    )
    if not files:
        return None
    digest = hashlib.sha256()
    for path in files:
        digest.update(str(path.relative_to(folder)).encode() + b"\0")
        digest.update((sha256_of(path) or "").encode() + b"\n")
    return digest.hexdigest()

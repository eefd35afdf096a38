"""Run a command in a private network namespace with loopback only (for anything that starts Ray).

Ray binds to the machine's network address even when told 127.0.0.1 (DESIGN.md, facts);
inside ``unshare -n`` only ``lo`` exists, so a test's Ray cluster is reachable from
nowhere else. Needs root (CI runs as root) and ``ip`` (iproute2, installed by
``scripts/dev.sh test``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def netns_env(**extra: str) -> dict[str, str]:
    """This environment with the worktree importable and headless rendering."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("DUALGUIDE_")}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
    env.setdefault("MUJOCO_GL", "egl")
    env.setdefault("PYOPENGL_PLATFORM", "egl")
    env.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    env.update(extra)
    return env


def run_in_netns(
    args: list[str],
    cwd: Path | str = ROOT,
    env: dict[str, str] | None = None,
    timeout: float = 300,
) -> subprocess.CompletedProcess:
    """``args`` run under ``unshare -n`` after bringing loopback up (text output captured)."""
    script = 'ip link set lo up && exec "$@"'
    return subprocess.run(
        ["unshare", "-n", "sh", "-c", script, "sh", *args],
        cwd=cwd,
        env=env or netns_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


CLI = [sys.executable, "-c", "from app.cli import main; main()"]

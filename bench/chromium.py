"""Debian's Chromium and the flags the benchmarks and the browser tests launch it with.

Headless, without the sandbox and the GPU, and without the background traffic (updates,
sync, first-run pages) that would add CPU or waits to what a test or a benchmark sees.
"""

from __future__ import annotations

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]

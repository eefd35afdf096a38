"""A committed RESULTS.md row comes out again: the real command on the shipped pool.

``dualguide preference`` runs in a fresh process with another BLAS kernel and one
thread (what a fresh machine changes), asks DRPL's first 10 queries on Lunar-Lander
(seed 0) and must give the committed alignment after each of them. The first 10 queries
of a run do not depend on its budget, so they match the committed 60-query run's rows.
"""

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
TASK, METHOD, SEED, QUERIES = "lunar-lander", "drpl", 0, 10


def test_committed_alignment_row_reproduces(tmp_path):
    committed = pd.read_csv(ROOT / "results" / "preference" / TASK / "alignment.csv")
    want = committed[
        (committed["method"] == METHOD)
        & (committed["seed"] == SEED)
        & (committed["queries"] <= QUERIES)
    ].sort_values("queries")
    assert len(want) == QUERIES + 1
    env = {
        **os.environ,
        "OPENBLAS_CORETYPE": "Nehalem",  # another BLAS kernel than the committed run's
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "DUALGUIDE_CACHE": str(tmp_path / "cache"),  # nothing cached: the shipped pool
        "PYTHONPATH": str(ROOT),
    }
    cmd = [
        sys.executable,
        "-c",
        "from app.cli import main; main()",
        "preference",
        "--task",
        TASK,
        "--method",
        METHOD,
        "--seeds",
        "1",
        "--queries",
        str(QUERIES),
        "--out",
        str(tmp_path / "out"),
    ]
    done = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    got = pd.read_csv(tmp_path / "out" / "alignment.csv").sort_values("queries")
    assert got["queries"].tolist() == want["queries"].tolist()
    assert got["alignment"].tolist() == pytest.approx(want["alignment"].tolist(), abs=1e-9)
    assert not (tmp_path / "cache").exists()

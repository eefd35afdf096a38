"""How close a learned reward is to the true one (as APReL's ``assessing/metrics.py``)."""

from __future__ import annotations

import numpy as np


def alignment(estimate: np.ndarray, true: np.ndarray) -> float:
    """Alignment: the cosine similarity between the estimated and the true theta."""
    e, t = np.asarray(estimate, float), np.asarray(true, float)
    denom = np.linalg.norm(e) * np.linalg.norm(t)
    if denom == 0:
        return 0.0
    return float(e @ t / denom)

"""How close a learned reward is to the true one (as APReL's ``assessing/metrics.py``)."""

from __future__ import annotations

import numpy as np

from learners.preference.numerics import dot, norm


def alignment(estimate: np.ndarray, true: np.ndarray) -> float:
    """Alignment: the cosine similarity between the estimated and the true theta."""
    e, t = np.asarray(estimate, float), np.asarray(true, float)
    denom = norm(e) * norm(t)
    if denom == 0:
        return 0.0
    return float(dot(e, t) / denom)

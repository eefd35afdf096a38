"""Scores of candidate queries under the current belief (as APReL's acquisition functions)."""

from __future__ import annotations

import numpy as np

from learners.preference.user_models import SoftmaxUser


def _entropy(p: np.ndarray) -> np.ndarray:
    p = np.clip(p, 1e-12, 1 - 1e-12)
    return -(p * np.log2(p) + (1 - p) * np.log2(1 - p))


def mutual_information(
    differences: np.ndarray, samples: np.ndarray, user_model: SoftmaxUser
) -> np.ndarray:
    """Expected information gain (bits) of each candidate pair about theta.

    differences: [C, d] rows Phi(a) - Phi(b); samples: [S, d] posterior samples.
    I(q; theta) = H(E_theta P(q | theta)) - E_theta H(P(q | theta)).
    """
    p = user_model.first_preferred_probability(samples, differences)  # [C, S]
    return _entropy(p.mean(axis=1)) - _entropy(p).mean(axis=1)

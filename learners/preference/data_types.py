"""A preference query and its answer, side by side (as APReL's ``learning/data_types.py``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FragmentKey = tuple[int, int, int]  # (pool trajectory, start, end)


@dataclass(frozen=True)
class PreferenceQuery:
    """Two fragments of the pool shown side by side, with their Phi."""

    a: FragmentKey
    b: FragmentKey
    features_a: np.ndarray
    features_b: np.ndarray

    @property
    def difference(self) -> np.ndarray:
        """Phi(a) - Phi(b)."""
        return np.asarray(self.features_a, float) - np.asarray(self.features_b, float)


@dataclass(frozen=True)
class Preference:
    """A teacher's answer to a query: 0 = the first fragment is better, 1 = the second."""

    query: PreferenceQuery
    answer: int

    @property
    def signed_difference(self) -> np.ndarray:
        """Phi(preferred) - Phi(other): what the softmax user model's likelihood needs."""
        d = self.query.difference
        return d if self.answer == 0 else -d

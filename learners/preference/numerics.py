"""Dot products and norms whose every bit is the same on any CPU and BLAS build.

A committed alignment must come out the same on a fresh machine (RESULTS.md). NumPy's
``@`` and ``np.linalg.norm`` call BLAS, whose kernel (chosen from the CPU at start-up,
or by ``OPENBLAS_CORETYPE``) sets the summation order and whether multiply-adds are
fused, so their last bits differ between machines. Those bits matter here: Phi counts
steps and the true weights are short decimals, so theta^T Phi(a) and theta^T Phi(b) can
be equal in exact arithmetic (Reaching: 2 x 0.06 = 0.12), and which one the rounding
makes larger decides the oracle's answer; the MH sampler's samples and the information
gain inherit the same bits. These helpers multiply elementwise (exact per element) and
sum with NumPy's own reduction, whose order depends only on the array shapes.
"""

from __future__ import annotations

import numpy as np


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """sum_k a[..., k] * b[..., k], broadcasting the leading axes (no BLAS)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return np.sum(a * b, axis=-1)


def outer_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """[A, B] matrix of row dot products of a [A, d] and b [B, d] (``a @ b.T`` without BLAS)."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    return dot(a[:, None, :], b[None, :, :])


def norm(v: np.ndarray, axis: int = -1, keepdims: bool = False) -> np.ndarray:
    """Euclidean norm along ``axis`` (no BLAS)."""
    v = np.asarray(v, dtype=np.float64)
    return np.sqrt(np.sum(v * v, axis=axis, keepdims=keepdims))


def strictly_greater(x: float, y: float, scale: float) -> bool:
    """x > y beyond rounding: False when they agree to 1e-9 of ``scale``.

    For the oracle's "r(xi) > r(xi') else 1": returns computed from short decimals times
    step counts that are equal in exact arithmetic must count as a tie on every machine,
    not as whichever side the last bit favours. Distinct returns differ by far more: the
    true weights are two-decimal numbers over their norm, so any difference of returns
    is a multiple of 0.01 / ||w|| (``features.TRUE_THETA``).
    """
    return x - y > 1e-9 * max(scale, 1.0)

"""The softmax (Bradley-Terry) user model of the belief (as APReL's ``SoftmaxUser``).

P(first preferred | theta) = sigmoid(beta * theta^T (Phi(a) - Phi(b))).
"""

from __future__ import annotations

import numpy as np

from learners.preference.numerics import outer_dot


def log_sigmoid(x: np.ndarray) -> np.ndarray:
    """log(1 / (1 + exp(-x))) without overflow."""
    return -np.logaddexp(0.0, -x)


class SoftmaxUser:
    """A Boltzmann-rational teacher with rationality ``beta`` over linear rewards.

    beta: rationality (larger = answers follow the reward difference more closely).
    """

    def __init__(self, beta: float = 1.0) -> None:
        self.beta = float(beta)

    def loglikelihood(self, weights: np.ndarray, signed_differences: np.ndarray) -> np.ndarray:
        """log P(answers | theta) for one theta [d] or a stack of them [S, d].

        signed_differences: [n, d] rows Phi(preferred) - Phi(other).
        """
        if np.ndim(weights) == 1:  # the MH sampler's hot path: one theta, no broadcasting
            if len(signed_differences) == 0:
                return np.float64(0.0)
            z = (signed_differences * weights).sum(axis=1)  # = numerics.dot, bit for bit
            return log_sigmoid(self.beta * z).sum()
        w = np.atleast_2d(weights)
        if len(signed_differences) == 0:
            out = np.zeros(len(w))
        else:
            out = log_sigmoid(self.beta * outer_dot(w, signed_differences)).sum(axis=1)
        return out if np.ndim(weights) == 2 else out[0]

    def loglikelihood_each(self, weights: np.ndarray, signed_differences: np.ndarray) -> np.ndarray:
        """log P(answers_c | theta_c) for C chains at once: weights [C, d], answers [C, n, d].

        Row c equals ``loglikelihood(weights[c], signed_differences[c])`` bit for bit: the
        same products, summed along the same axes over the same lengths (NumPy's pairwise
        sum per row), so chains run together step as each would alone.
        """
        z = (signed_differences * weights[:, None, :]).sum(axis=2)
        return log_sigmoid(self.beta * z).sum(axis=1)

    def first_preferred_probability(self, weights: np.ndarray, differences: np.ndarray):
        """P(first better) for candidate pairs [C, d] under samples [S, d]: a [C, S] array."""
        z = self.beta * outer_dot(differences, weights)
        return np.exp(log_sigmoid(z))

    def respond(self, theta: np.ndarray, difference: np.ndarray, rng: np.random.Generator) -> int:
        """A sampled answer (0 first, 1 second) to a pair with Phi(a) - Phi(b) = difference."""
        p = float(self.first_preferred_probability(theta, np.atleast_2d(difference))[0, 0])
        return 0 if rng.random() < p else 1

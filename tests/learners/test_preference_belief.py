"""The sampled belief over theta: the posterior moves toward the teacher's theta."""

import numpy as np

from learners.preference.acquisition_functions import mutual_information
from learners.preference.belief_models import SamplingBasedBelief
from learners.preference.data_types import Preference, PreferenceQuery
from learners.preference.metrics import alignment
from learners.preference.user_models import SoftmaxUser


def _answers(theta, n, rng):
    out = []
    for i in range(n):
        fa, fb = rng.integers(0, 6, size=(2, len(theta))).astype(float)
        q = PreferenceQuery((i, 0, 1), (i, 1, 2), fa, fb)
        out.append(Preference(q, 0 if theta @ fa > theta @ fb else 1))
    return out


def test_posterior_moves_toward_known_theta():
    rng = np.random.default_rng(3)
    theta = np.array([0.6, -0.5, 0.1, 0.6])
    theta /= np.linalg.norm(theta)
    belief = SamplingBasedBelief(4, SoftmaxUser(1.0), np.random.default_rng(0))
    before = alignment(belief.mean, theta)
    data = _answers(theta, 40, rng)
    belief.update(data[:5])
    after5 = alignment(belief.mean, theta)
    belief.update(data[5:])
    after40 = alignment(belief.mean, theta)
    assert after40 > 0.95, (before, after5, after40)
    assert after40 > before + 0.2
    assert belief.samples.shape == (100, 4)
    # samples on the unit sphere (proposals are renormalised), the chain moved
    assert np.allclose(np.linalg.norm(belief.samples, axis=1), 1.0)
    assert 0.0 < belief.acceptance_rate < 1.0


def test_opposite_answers_give_opposite_estimate():
    theta = np.array([1.0, 0.0, 0.0])
    rng = np.random.default_rng(1)
    data = _answers(theta, 25, rng)
    flipped = [Preference(p.query, 1 - p.answer) for p in data]
    b1 = SamplingBasedBelief(3, SoftmaxUser(1.0), np.random.default_rng(0))
    b2 = SamplingBasedBelief(3, SoftmaxUser(1.0), np.random.default_rng(0))
    b1.update(data)
    b2.update(flipped)
    assert alignment(b1.mean, theta) > 0.9
    assert alignment(b2.mean, theta) < -0.9


def test_information_gain_prefers_uncertain_pairs():
    user = SoftmaxUser(1.0)
    samples = np.array([[1.0, 0.0]] * 50 + [[-1.0, 0.0]] * 50)  # split on dimension 0 only
    diffs = np.array([[3.0, 0.0], [0.0, 3.0], [0.0, 0.0]])
    mi = mutual_information(diffs, samples, user)
    assert mi[0] > mi[1] + 0.3  # asking along the disputed dimension is informative
    assert abs(mi[2]) < 1e-9  # identical fragments teach nothing

"""The belief over theta: a sampled posterior (as APReL's ``SamplingBasedBelief``).

Metropolis-Hastings with APReL's settings: ``num_samples`` samples kept (100) after a
burn-in of ``burnin`` steps (200), one every ``thin`` steps (20); proposal theta +
N(0, sigma^2 I) with sigma = 0.05, renormalised to the unit sphere; a uniform prior on the
unit ball (so every proposal has the same prior). Each chain starts from the previous
estimate. The likelihood of every answer so far is one matrix product per MH step.

Look-ahead copies of one belief (the same samples and random generator's state), each
with another possible answer added, can resample together (:func:`lockstep_update_pieces`):
their chains use the same random numbers, so their steps are computed as one NumPy
operation over the chains, which costs about what one chain does, and each copy ends bit
for bit as its own :meth:`SamplingBasedBelief.update` would leave it.

The chain can also run in pieces (:meth:`SamplingBasedBelief.update_pieces`, a generator
that pauses every ``MH_STEPS_PER_PIECE`` steps): the same steps on the same numbers, so
the same samples bit for bit, but a caller can stop between pieces (the web worker's
look-ahead, which must notice an answer within milliseconds, not after a whole chain).
"""

from __future__ import annotations

import math
from collections.abc import Generator, Sequence
from typing import TypeVar

import numpy as np

from learners.preference.data_types import Preference
from learners.preference.numerics import norm
from learners.preference.user_models import SoftmaxUser

MH_STEPS_PER_PIECE = 100  # a few milliseconds of the chain between two pauses
T = TypeVar("T")


def drain(pieces: Generator[None, None, T]) -> T:
    """Run a generator of pieces to its end and return its value."""
    while True:
        try:
            next(pieces)
        except StopIteration as stop:
            return stop.value


def random_unit_vector(dim: int, rng: np.random.Generator) -> np.ndarray:
    """A direction drawn uniformly on the unit sphere."""
    v = rng.normal(size=dim)
    return v / norm(v)


class SamplingBasedBelief:
    """Posterior samples of theta given the answers so far.

    dim: number of reward features.
    user_model: the likelihood of an answer given theta.
    num_samples, burnin, thin, proposal_sigma: the MH sampler's settings.
    rng: the random generator (owned by the learner, so that its state can be saved).
    """

    def __init__(
        self,
        dim: int,
        user_model: SoftmaxUser,
        rng: np.random.Generator,
        num_samples: int = 100,
        burnin: int = 200,
        thin: int = 20,
        proposal_sigma: float = 0.05,
    ) -> None:
        self.dim = dim
        self.user_model = user_model
        self.rng = rng
        self.num_samples, self.burnin, self.thin = num_samples, burnin, thin
        self.proposal_sigma = proposal_sigma
        self.dataset: list[Preference] = []
        self._diffs = np.zeros((0, dim))
        self.acceptance_rate = float("nan")
        self.samples = self._prior_samples()

    def _prior_samples(self) -> np.ndarray:
        # Uniform on the unit ball: a direction times radius U^(1/d).
        v = self.rng.normal(size=(self.num_samples, self.dim))
        v /= norm(v, axis=1, keepdims=True)
        return v * self.rng.random((self.num_samples, 1)) ** (1.0 / self.dim)

    @property
    def mean(self) -> np.ndarray:
        """The posterior mean of theta, normalised to unit length: the estimate."""
        m = self.samples.mean(axis=0)
        n = norm(m)
        return m / n if n > 0 else m

    def set_dataset(self, data: list[Preference]) -> None:
        """Replace the answers (e.g. a resumed run's), without resampling."""
        self.dataset = list(data)
        self._diffs = np.array([p.signed_difference for p in self.dataset]).reshape(-1, self.dim)

    def adopt(self, other: SamplingBasedBelief) -> None:
        """Take over ``other``'s answers and samples (a look-ahead copy that learnt one more)."""
        self.dataset = other.dataset
        self._diffs = other._diffs
        self.samples = other.samples
        self.acceptance_rate = other.acceptance_rate

    def update(self, data: Preference | list[Preference]) -> None:
        """Add answers and resample the posterior."""
        drain(self.update_pieces(data))

    def update_pieces(self, data: Preference | list[Preference]) -> Generator[None, None, None]:
        """:meth:`update`, pausing every ``MH_STEPS_PER_PIECE`` steps of the chain."""
        data = [data] if isinstance(data, Preference) else list(data)
        self.set_dataset(self.dataset + data)
        self.samples = yield from self.sample_pieces(self._start())

    def create_samples(self, initial_point: np.ndarray) -> np.ndarray:
        """Run one MH chain from ``initial_point`` and keep its thinned samples."""
        return drain(self.sample_pieces(initial_point))

    def sample_pieces(self, initial_point: np.ndarray) -> Generator[None, None, np.ndarray]:
        """:meth:`create_samples` in pieces: pauses every ``MH_STEPS_PER_PIECE`` steps."""
        return (yield from self._chain(initial_point, *self._chain_numbers()))

    def _start(self) -> np.ndarray:
        """Where an update's chain starts: the estimate, or a random direction before any."""
        return self.mean if norm(self.mean) > 0 else random_unit_vector(self.dim, self.rng)

    def _chain_numbers(self) -> tuple[np.ndarray, np.ndarray]:
        """A chain's random numbers, drawn up front: proposal noise and log uniforms."""
        steps = self.burnin + self.thin * self.num_samples
        noise = self.rng.normal(scale=self.proposal_sigma, size=(steps, self.dim))
        return noise, np.log(self.rng.random(steps))

    def _chain(
        self, initial_point: np.ndarray, noise: np.ndarray, log_u: np.ndarray
    ) -> Generator[None, None, np.ndarray]:
        """The MH chain on drawn numbers (proposal noise, log uniforms), in pieces."""
        steps = len(noise)
        cur = np.asarray(initial_point, float) / norm(initial_point)
        cur_lp = self.user_model.loglikelihood(cur, self._diffs)
        kept = np.empty((self.num_samples, self.dim))
        accepted = 0
        for t in range(steps):
            nxt = cur + noise[t]
            nxt /= math.sqrt((nxt * nxt).sum())  # = numerics.norm, bit for bit, but faster
            nxt_lp = self.user_model.loglikelihood(nxt, self._diffs)
            if log_u[t] < nxt_lp - cur_lp:
                cur, cur_lp = nxt, nxt_lp
                accepted += 1
            k = t - self.burnin
            if k >= 0 and (k + 1) % self.thin == 0:
                kept[k // self.thin] = cur
            if (t + 1) % MH_STEPS_PER_PIECE == 0:
                yield
        self.acceptance_rate = accepted / steps
        return kept


def lockstep_update_pieces(
    beliefs: Sequence[SamplingBasedBelief], data: Sequence[Preference]
) -> Generator[None, None, None]:
    """``beliefs[c].update(data[c])`` for every c, the chains run together, in pieces.

    The beliefs must be copies of one belief (same samples, same user model and chain
    settings, random generators in the same state); then each draws the same noise, and
    their chains step in lockstep: one NumPy operation per step for all of them. Each
    belief ends with exactly the samples, acceptance rate and generator state of its own
    ``update`` (tests/learners/test_preference_lookahead.py). Beliefs that are not such
    copies are updated one after the other (the same result, without the saving).
    """
    if len(beliefs) != len(data):
        raise ValueError("one answer per belief")
    if not beliefs:
        return
    for belief, answer in zip(beliefs, data, strict=True):
        belief.set_dataset([*belief.dataset, answer])
    # each generator draws its own numbers (so each is left as its update leaves it)
    starts, noises, log_us = [], [], []
    for b in beliefs:
        starts.append(b._start())
        noise, log_u = b._chain_numbers()
        noises.append(noise)
        log_us.append(log_u)
    first = beliefs[0]
    together = all(
        b.user_model.beta == first.user_model.beta
        and (b.burnin, b.thin, b.num_samples) == (first.burnin, first.thin, first.num_samples)
        and b._diffs.shape == first._diffs.shape
        and np.array_equal(s, starts[0])
        and np.array_equal(n, noises[0])
        and np.array_equal(u, log_us[0])
        for b, s, n, u in zip(beliefs, starts, noises, log_us, strict=True)
    )
    if not together:
        for b, s, n, u in zip(beliefs, starts, noises, log_us, strict=True):
            b.samples = yield from b._chain(s, n, u)
        return
    kept = yield from _lockstep_chain(beliefs, np.stack(starts), noises[0], log_us[0])
    for c, b in enumerate(beliefs):
        b.samples = kept[c]


def _lockstep_chain(
    beliefs: Sequence[SamplingBasedBelief],
    starts: np.ndarray,
    noise: np.ndarray,
    log_u: np.ndarray,
) -> Generator[None, None, np.ndarray]:
    """:meth:`SamplingBasedBelief._chain` of every belief at once: [C, num_samples, d]."""
    first = beliefs[0]
    diffs = np.stack([b._diffs for b in beliefs])  # [C, n, d]
    model = first.user_model
    cur = starts / norm(starts, axis=1, keepdims=True)
    cur_lp = model.loglikelihood_each(cur, diffs)
    kept = np.empty((len(beliefs), first.num_samples, first.dim))
    accepted = np.zeros(len(beliefs), dtype=int)
    for t in range(len(noise)):
        nxt = cur + noise[t]
        nxt /= np.sqrt((nxt * nxt).sum(axis=1))[:, None]  # each row as the chain's norm
        nxt_lp = model.loglikelihood_each(nxt, diffs)
        move = log_u[t] < nxt_lp - cur_lp
        if move.all():  # (the common case: no masking)
            cur, cur_lp = nxt, nxt_lp
            accepted += 1
        elif move.any():
            cur = np.where(move[:, None], nxt, cur)
            cur_lp = np.where(move, nxt_lp, cur_lp)
            accepted += move
        k = t - first.burnin
        if k >= 0 and (k + 1) % first.thin == 0:
            kept[:, k // first.thin] = cur
        if (t + 1) % MH_STEPS_PER_PIECE == 0:
            yield
    for c, b in enumerate(beliefs):
        b.acceptance_rate = int(accepted[c]) / len(noise)
    return kept

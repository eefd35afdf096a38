"""Preference learner speed: time from an answer to the next query ready, per method.

What: for each method, the wall time of one learner step minus the teacher's time (the
belief update after the answer plus the choice of the next pair), over a full Table 5 run
on the cached 120-trajectory pool of a task; and the Metropolis-Hastings update with the
vectorised likelihood (one matrix product per MH step) against a baseline that sums the
log-likelihood answer by answer in Python, measured in the same run.

Run: .venv/bin/python -P bench/preference.py [--task reaching-sim]  (-P: bench/learners.py
would otherwise shadow the learners package)
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from learners.preference import (
    TRUE_THETA,
    PreferenceLearner,
    PreferenceOracle,
    load_or_collect_pool,
    preset,
)
from learners.preference.belief_models import SamplingBasedBelief
from learners.preference.user_models import SoftmaxUser, log_sigmoid
from sim.catalog import REACHING_SIM


class LoopUser(SoftmaxUser):
    """Baseline: the same likelihood, summed answer by answer in Python."""

    def loglikelihood(self, weights, signed_differences):
        w = np.asarray(weights, float)
        return sum(float(log_sigmoid(self.beta * (w @ d))) for d in signed_differences)


def step_times(task: str, method: str, seed: int, pool) -> np.ndarray:
    oracle = PreferenceOracle(TRUE_THETA[task])
    learner = PreferenceLearner(task, method, oracle, seed=seed, pool=pool)
    out = []
    while not learner.done:
        t0 = time.perf_counter()
        learner.step()
        out.append(time.perf_counter() - t0)
    return np.array(out)


def mh_time(user: SoftmaxUser, diffs: np.ndarray, repeats: int = 3) -> float:
    belief = SamplingBasedBelief(diffs.shape[1], user, np.random.default_rng(0))
    belief._diffs = diffs
    t0 = time.perf_counter()
    for _ in range(repeats):
        belief.create_samples(np.ones(diffs.shape[1]))
    return (time.perf_counter() - t0) / repeats


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default=REACHING_SIM.name)
    ap.add_argument("--seeds", type=int, default=2)
    args = ap.parse_args()
    cfg = preset(args.task)
    pool = load_or_collect_pool(args.task, cfg.pool_size, cfg.pool_seed, horizon=cfg.pool_horizon)
    print(f"task {args.task}, budget {cfg.queries} queries, pool {len(pool)} trajectories")
    for method in ("drpl", "drpl-ss", "random_fragment", "full_trajectory"):
        t = np.concatenate([step_times(args.task, method, s, pool) for s in range(args.seeds)])
        print(
            f"{method:16s} answer -> next query: mean {1e3 * t.mean():6.1f} ms, "
            f"p95 {1e3 * np.percentile(t, 95):6.1f} ms, max {1e3 * t.max():6.1f} ms"
        )
    diffs = np.random.default_rng(1).integers(-10, 10, size=(cfg.queries, pool.dim)).astype(float)
    fast, slow = mh_time(SoftmaxUser(cfg.beta), diffs), mh_time(LoopUser(cfg.beta), diffs, 1)
    print(
        f"MH update with {cfg.queries} answers: vectorised {1e3 * fast:.0f} ms, "
        f"per-answer loop {1e3 * slow:.0f} ms, speed-up x{slow / fast:.1f}"
    )


if __name__ == "__main__":
    main()

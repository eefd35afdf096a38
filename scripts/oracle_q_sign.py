"""The sign and spread of an oracle's Q*(s, a*) on states of its own episodes.

Raw Eq. 1 (-1 iff Q*(s, a) < alpha Q*(s, a*)) turns strict when Q*(s, a*) < 0; this prints
whether that happens, and how often a uniformly random action's Q* is within Eq. 1's 0.1 %
of a*'s (4 episodes of up to 60 steps, each step taken as a* or a random action by a coin).

    .venv/bin/python scripts/oracle_q_sign.py TASK MODEL_ZIP
"""

import sys

import numpy as np

from learners.evaluative.tasks import make_env
from learners.evaluative.teachers import EFOracle


def main(task: str, path: str) -> None:
    oracle = EFOracle.load(path, rule="authors", seed=0)
    env = make_env(task, rules="authors")
    rng = np.random.default_rng(0)
    env.action_space.seed(0)
    q_star, q_random = [], []
    for episode in range(4):
        obs, _ = env.reset(seed=episode)
        for _ in range(60):
            a_star = oracle.best_action(obs)
            random_action = env.action_space.sample()
            q = oracle.q_values(obs, np.stack([a_star, random_action]))
            q_star.append(q[0])
            q_random.append(q[1])
            action = a_star if rng.random() < 0.5 else random_action
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
    qs, qr = np.array(q_star), np.array(q_random)
    print(
        f"{task}: Q*(s, a*) min {qs.min():.2f}, median {np.median(qs):.2f}, max {qs.max():.2f}, "
        f"negative in {np.mean(qs < 0):.3f} of {len(qs)} states; a random action within 0.1 % "
        f"of a* in {np.mean(qr >= 0.999 * qs):.3f}"
    )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])

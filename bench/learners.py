"""Learner overhead: env steps/s of the EF/DREF learner against plain SB3 SAC, same networks.

Both train on sim's Lunar-Lander with the same hyperparameters (a preset, default the CPU
sweep preset lunar-lander-cpu), one torch thread, in the same process, interleaved
(plain, ef-100, dref, plain, ...) so that load on the shared machine hits all alike. The
learner's figure includes everything it adds per step: the scene graph, the query rule,
the teacher's answer (EF-100%: every step), the human critic's regression and the mixed
actor loss. Each algorithm runs with the SAC oracle as teacher (``/oracle``, the synthetic
human's own cost included) and with a scripted teacher that costs nothing (``/scripted``:
the learner's overhead alone, what a study with a person adds to the machine). Prints a JSON line per measurement and the ratios (median over rounds).

    .venv/bin/python bench/learners.py --steps 1500 --rounds 3
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

# This file is named like the package it measures: run as a script, its own folder must
# not shadow ``learners``.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent.resolve()]

import torch as th  # noqa: E402
from stable_baselines3 import SAC  # noqa: E402

from learners.evaluative import CPU_PRESETS, PRESETS, EFOracle, build_learner  # noqa: E402
from learners.evaluative.tasks import make_env  # noqa: E402


class ScriptedTeacher:
    """A teacher that costs nothing (main engine off = good): isolates the learner's cost."""

    wants_snapshots = False

    def evaluate(self, query) -> int:
        return 1 if query.action[0] <= 0 else -1

    def compare(self, a, b) -> int:
        return 0


def plain_sac_steps_per_s(config, steps: int, seed: int) -> float:
    """Env steps/s of stable-baselines3's own SAC with the learner's networks and settings."""
    model = SAC(
        "MlpPolicy",
        make_env("lunar-lander", seed=seed),
        learning_rate=config.learning_rate,
        buffer_size=config.buffer_size,
        learning_starts=config.learning_starts,
        batch_size=config.batch_size,
        tau=config.tau,
        gamma=config.gamma,
        train_freq=1,
        gradient_steps=config.gradient_steps,
        policy_kwargs={"net_arch": list(config.net_arch)},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    model.learn(config.learning_starts)  # warm-up (random actions) is not timed
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def learner_steps_per_s(config, algo: str, teacher, steps: int, seed: int) -> float:
    """Env steps/s of the evaluative learner (after the same untimed warm-up)."""
    learner = build_learner("lunar-lander", algo, teacher, config, seed=seed)
    learner.learn(config.learning_starts)
    start = time.perf_counter()
    learner.learn(config.learning_starts + steps)
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1500, help="timed steps per measurement")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--preset", default="lunar-lander-cpu")
    parser.add_argument("--algos", default="ef-100,dref,sac")
    args = parser.parse_args()
    th.set_num_threads(1)
    config = {**PRESETS, **CPU_PRESETS}[args.preset].replace(learning_starts=500)
    teachers = {"oracle": EFOracle.for_task("lunar-lander"), "scripted": ScriptedTeacher()}
    algos = [f"{a}/{t}" for a in args.algos.split(",") for t in teachers]
    rates: dict[str, list[float]] = {"sac (SB3)": [], **{a: [] for a in algos}}
    for r in range(args.rounds):
        rates["sac (SB3)"].append(plain_sac_steps_per_s(config, args.steps, seed=r))
        for name in algos:
            algo, teacher = name.split("/")
            rates[name].append(
                learner_steps_per_s(config, algo, teachers[teacher], args.steps, seed=r)
            )
        print(json.dumps({"round": r, **{k: round(v[-1], 1) for k, v in rates.items()}}))
    base = statistics.median(rates["sac (SB3)"])
    summary = {
        "preset": args.preset,
        "net_arch": list(config.net_arch),
        "batch_size": config.batch_size,
        "gradient_steps": config.gradient_steps,
        "steps": args.steps,
        "rounds": args.rounds,
        "median_steps_per_s": {k: round(statistics.median(v), 1) for k, v in rates.items()},
        "ratio_to_sb3_sac": {
            a: round(
                statistics.median(
                    [x / y for x, y in zip(rates[a], rates["sac (SB3)"], strict=True)]
                ),
                3,
            )
            for a in algos
        },
        "ratio_of_medians": {a: round(statistics.median(rates[a]) / base, 3) for a in algos},
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()

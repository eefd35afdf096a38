"""Learner overhead: env steps/s of the EF/DREF learner against plain SB3 SAC, same networks.

Both train on sim's Lunar-Lander with the same hyperparameters (a preset, default the CPU
sweep preset lunar-lander-cpu), one torch thread, in the same process, interleaved in
turns of ``--chunk`` steps (plain, ef-100, dref, sac-through-the-learner, plain, ...) so that
load on the shared machine hits all alike. The
learner's figure includes everything it adds per step: the scene graph, the query rule,
the teacher's answer (EF-100%: every step), the human critic's regression and the mixed
actor loss. Each algorithm runs with the SAC oracle as teacher (``/oracle``, the synthetic
human's own cost included) and with a scripted teacher that costs nothing (``/scripted``:
the learner's overhead alone, what a study with a person adds to the machine). Prints one
JSON line: steps/s of each, its ratio to plain SB3 SAC, and the machine's 1-minute load
average before and after the timed part.

    nice -n 5 .venv/bin/python -P bench/learners.py --steps 1000 --chunk 50
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

# This file is named like the package it measures: run as a script, its own folder must
# not shadow ``learners``.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent.resolve()]

import torch as th  # noqa: E402
from stable_baselines3 import SAC  # noqa: E402

from learners.evaluative import CPU_PRESETS, PRESETS, EFOracle, build_learner  # noqa: E402
from learners.evaluative.config import sac_kwargs  # noqa: E402
from learners.evaluative.tasks import make_env  # noqa: E402
from sim.catalog import LUNAR_LANDER  # noqa: E402


class ScriptedTeacher:
    """A teacher that costs nothing (main engine off = good): isolates the learner's cost."""

    wants_snapshots = False

    def evaluate(self, query) -> int:
        return 1 if query.action[0] <= 0 else -1

    def compare(self, a, b) -> int:
        return 0


def plain_sac(config, seed: int) -> SAC:
    """stable-baselines3's own SAC with the learner's networks and settings, warmed up."""
    model = SAC(
        "MlpPolicy",
        make_env(LUNAR_LANDER.name, seed=seed),
        **sac_kwargs(config, seed),
    )
    model.learn(config.learning_starts + 1)  # warm-up (random actions) is not timed
    return model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="timed steps per learner")
    parser.add_argument("--chunk", type=int, default=50, help="steps per turn")
    parser.add_argument("--preset", default="lunar-lander-cpu")
    parser.add_argument("--algos", default="ef-100,dref,sac")
    args = parser.parse_args()
    th.set_num_threads(1)
    config = {**PRESETS, **CPU_PRESETS}[args.preset].replace(learning_starts=500)
    teachers = {"oracle": EFOracle.for_task(LUNAR_LANDER.name), "scripted": ScriptedTeacher()}
    base = plain_sac(config, seed=0)
    learners = {}
    for algo in args.algos.split(","):
        for name, teacher in teachers.items():
            learner = build_learner(LUNAR_LANDER.name, algo, teacher, config, seed=0)
            learner.learn(config.learning_starts + 1)
            learners[f"{algo}/{name}"] = learner
    # Turns of `chunk` steps, round robin: load on the shared machine hits all alike.
    seconds = {"sac (SB3)": 0.0, **{k: 0.0 for k in learners}}
    load_before = os.getloadavg()[0]
    for _ in range(args.steps // args.chunk):
        start = time.perf_counter()
        base.learn(args.chunk, reset_num_timesteps=False)
        seconds["sac (SB3)"] += time.perf_counter() - start
        for key, learner in learners.items():
            start = time.perf_counter()
            learner.learn(learner.num_timesteps + args.chunk)
            seconds[key] += time.perf_counter() - start
    rate = {k: args.steps / v for k, v in seconds.items()}
    summary = {
        "preset": args.preset,
        "net_arch": list(config.net_arch),
        "batch_size": config.batch_size,
        "gradient_steps": config.gradient_steps,
        "timed_steps": args.steps,
        "chunk": args.chunk,
        "steps_per_s": {k: round(v, 1) for k, v in rate.items()},
        "ratio_to_sb3_sac": {k: round(v / rate["sac (SB3)"], 3) for k, v in rate.items()},
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()

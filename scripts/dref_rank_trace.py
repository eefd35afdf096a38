"""Replay a sweep's DREF run and trace its query rule per step (why it stops asking).

Builds the same run as ``dualguide simulate --task T --algo dref --seeds ... --preset T-10k
--oracle-rule authors --reward-scale 2.5`` on Reaching, 25 on Placing (same seed, so the same queries: the trace's
query count is checked against the committed per-step log), and writes per step the
current abstract state's slot (order of first visit), its n(g), aRPE(g), UCB(g) and rank
among the told states, whether DREF asked, plus the final table (n, aRPE, UCB per state).

    PYTHONPATH=. .venv/bin/python scripts/dref_rank_trace.py --task reaching-sim \
        --seeds 0 1 2 --steps 4000 --out results/evaluative/reaching-sim/dref_trace
"""

from __future__ import annotations

import argparse
import collections
import csv
import gzip
import json
import os
from pathlib import Path

import numpy as np

from sim.catalog import REACHING_SIM

os.environ.setdefault("MUJOCO_GL", "egl")


def trace(task: str, seed: int, steps: int, out: Path, sweep: Path) -> dict:
    from experiments.evaluative.simulate import config_for, fidelity_spec, make_teacher
    from learners.evaluative.learner import build_learner

    spec = fidelity_spec(task, "dref", seed, steps, out)
    learner = build_learner(task, "dref", make_teacher(spec), config_for(spec), seed=seed)
    strategy = learner.env.strategy
    decided: list[dict] = []
    ask = strategy.should_query

    def should_query(g: np.ndarray) -> bool:
        slot = strategy._slot(g)
        decided.append(
            {
                "slot": slot,
                "n": int(strategy.counts[slot]),
                "arpe": round(float(strategy.arpe[slot]), 4),
                "ucb": round(float(strategy.ucb()[slot]), 4),
                "rank": strategy.ucb_rank(g),
                "told": int((strategy.counts > 0).sum()),
            }
        )
        return ask(g)

    strategy.should_query = should_query
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"dref_seed{seed}_trace.csv.gz"
    with gzip.open(path, "wt", newline="") as f:
        writer = csv.DictWriter(
            f, ["step", "slot", "n", "arpe", "ucb", "rank", "told", "queried", "success"]
        )
        writer.writeheader()

        def on_step(record: dict) -> None:
            writer.writerow(
                {
                    "step": record["step"],
                    **decided[-1],
                    "queried": int(record["queried"]),
                    "success": int(record["success"]),
                }
            )

        learner.learn(steps, progress=on_step)
    with gzip.open(sweep / "logs" / f"dref_seed{seed}.csv.gz", "rt") as f:
        swept = sum(int(r["queried"]) for r in csv.DictReader(f) if int(r["step"]) <= steps)
    n_total = strategy.counts.sum()
    late = [d["slot"] for d in decided[steps // 2 :]]
    return {
        "seed": seed,
        "steps": steps,
        "queries": int(learner.env.counts.queries),
        "queries_in_sweep_log": swept,
        "states": [
            {
                "scene_graph": [
                    int(b) for b in np.unpackbits(np.frombuffer(k[:-1], np.uint8))[: k[-1]]
                ],
                "n": int(n),
                "arpe": round(float(a), 3),
                "ucb": round(float(a + strategy.ucb_c * np.sqrt(2 * n_total / (n + 1))), 3),
                "share_of_second_half": round(late.count(i) / len(late), 3),
            }
            for i, (k, n, a) in enumerate(
                zip(strategy.index, strategy.counts, strategy.arpe, strict=True)
            )
        ],
        "ranks_in_second_half": dict(
            sorted(collections.Counter(d["rank"] for d in decided[steps // 2 :]).items())
        ),
        "rank_threshold": strategy.rank_threshold,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default=REACHING_SIM.name)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--sweep", type=Path, default=Path("results/evaluative"))
    args = parser.parse_args()
    out = args.out or args.sweep / args.task / "dref_trace"
    summary = [trace(args.task, s, args.steps, out, args.sweep / args.task) for s in args.seeds]
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    for row in summary:
        same = "same as" if row["queries"] == row["queries_in_sweep_log"] else "DIFFERENT from"
        print(
            f"seed {row['seed']}: {row['queries']} queries in {row['steps']} steps ({same} the sweep log)"
        )
        for state in row["states"]:
            print("  ", state)
        print("   ranks in the second half:", row["ranks_in_second_half"])


if __name__ == "__main__":
    main()

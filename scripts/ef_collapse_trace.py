"""Replay an EF run on Reaching-Sim and trace what the synthetic human approves (why EF collapses).

Every EF condition of the Reaching-Sim sweep rises and then stops succeeding while the
oracle's share of +1 labels keeps growing (``scripts/fidelity_bins.py``). This replays
one EF run (the sweep's settings: ``--preset reaching-sim-10k --oracle-rule authors
--reward-scale authors``) on seeds that are *not* the reported ones and records, per
step: the end effector (x, y), the action, the oracle's Q*(s, a) and Q*(s, a*) (a*
sampled, the authors' rule), the label, success and episode end. Then, in windows of
500 steps, it puts three questions to the oracle on the states the learner visited:

- ``approve``: the share of the learner's actions labelled +1;
- ``random_approve``, ``forward_approve``, ``backward_approve``: the share of uniformly
  random actions, of a full step towards the target and of a small step away from it
  that the same rule labels +1 in those states (how much a label there tells apart);
- ``oracle_reaches``: from a sample of those states, whether the oracle's own
  deterministic policy reaches the target within the episode's remaining steps (so the
  states are not dead ends).

    PYTHONPATH=. .venv/bin/python scripts/ef_collapse_trace.py --algo ef-100 --seeds 5 6 \
        --steps 4000 --out results/evaluative/reaching-sim/ef_trace

``--oracle ZIP`` replays with another synthetic human (e.g. one trained longer), to see
how much of the collapse the labels decide.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
import os
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

TASK = "reaching-sim"
WINDOW = 500


# a full step towards the target (+y, 2.5 cm) and a small one away from it (-y, 0.75 cm)
FORWARD = np.array([0.0, 1.0], np.float32)
BACKWARD = np.array([0.0, -0.3], np.float32)


def _approves(oracle, state: np.ndarray, action: np.ndarray, step: int) -> bool:
    """The oracle's rule on (state, action) at learner step ``step`` (its own a* draw)."""
    from learners.teacher import EvaluativeQuery

    query = EvaluativeQuery(
        step=step,
        state=np.asarray(state, np.float32),
        action=np.asarray(action, np.float32),
        abstract_state=np.zeros(4, bool),
    )
    return oracle.evaluate(query) > 0


def _oracle_reaches(oracle, env, states: np.ndarray, horizon: int) -> float:
    """Share of ``states`` from which the oracle's deterministic policy enters the target."""
    reached = 0
    for s in states:
        env.reset(seed=0)
        lo, hi = env.layout.workspace_low, env.layout.workspace_high
        env.place(np.clip(s, lo, hi))  # a measured state may sit a few mm past the edge
        for _ in range(horizon):
            _, _, terminated, truncated, _ = env.step(oracle.best_action(env.state()))
            if terminated:
                reached += 1
                break
            if truncated:
                break
    return reached / max(1, len(states))


def trace(algo: str, seed: int, steps: int, out: Path, oracle_path: Path | None = None) -> dict:
    import torch as th

    import sim
    from experiments.evaluative.simulate import RunSpec, make_teacher
    from learners.evaluative.config import AUTHORS_REWARD_SCALE, resolve_preset
    from learners.evaluative.learner import build_learner

    spec = RunSpec(
        task=TASK,
        algo=algo,
        seed=seed,
        steps=steps,
        out_dir=str(out),
        preset=f"{TASK}-10k",
        oracle_rule="authors",
    )
    config = resolve_preset(TASK, spec.preset).replace(reward_scale=AUTHORS_REWARD_SCALE[TASK])
    if oracle_path is None:
        oracle = make_teacher(spec)
    else:  # another synthetic human (a check of the labels' part, not a sweep setting)
        from learners.evaluative.teachers import EFOracle

        oracle = EFOracle.load(oracle_path, rule="authors", seed=seed)
    learner = build_learner(TASK, algo, oracle, config, seed=seed)
    policy = oracle.model.policy
    rows: list[dict] = []
    told: dict[int, dict] = {}
    evaluate = oracle.evaluate

    def traced(query):  # the oracle's answer, with the two Q values it compared
        obs = oracle._obs(query.state, 1)
        with th.no_grad():
            a_star = oracle.sampled_action(query.state, query.step)
            action = th.as_tensor(policy.scale_action(np.asarray(query.action, np.float32)))
            both = th.cat([action.reshape(1, -1).clamp(-1.0, 1.0), a_star], dim=0)
            q_a, q_star = oracle._q(obs.expand(2, -1), both).tolist()
        label = evaluate(query)
        told[query.step] = {"q_a": q_a, "q_star": q_star, "label": label}
        return label

    oracle.evaluate = traced

    def on_step(record: dict) -> None:
        step = record["step"]
        t = told.get(step, {})
        rows.append(
            {
                "step": step,
                "q_a": round(t.get("q_a", np.nan), 4),
                "q_star": round(t.get("q_star", np.nan), 4),
                "label": t.get("label", 0),
                "success": int(record["success"]),
                "done": int(record["done"]),
            }
        )

    # the queried states themselves (x, y) come with the queries: keep them per step
    states: dict[int, np.ndarray] = {}
    actions: dict[int, np.ndarray] = {}
    inner = oracle.evaluate

    def keep(query):
        states[query.step] = np.asarray(query.state, np.float64)
        actions[query.step] = np.asarray(query.action, np.float64)
        return inner(query)

    oracle.evaluate = keep
    learner.learn(steps, progress=on_step)
    oracle.evaluate = evaluate  # the probes below must not land in the trace

    probe_env = sim.make(TASK)
    rng = np.random.default_rng([seed, 0xC011])
    windows = []
    for lo in range(0, steps, WINDOW):
        hi = lo + WINDOW
        told_steps = [s for s in range(lo + 1, hi + 1) if s in states]
        if not told_steps:
            continue
        xs = np.stack([states[s] for s in told_steps])
        labels = np.array([told[s]["label"] for s in told_steps])
        random_labels = [
            _approves(oracle, states[s], rng.uniform(-1, 1, size=2), s) for s in told_steps
        ]
        forward = [_approves(oracle, states[s], FORWARD, s) for s in told_steps]
        backward = [_approves(oracle, states[s], BACKWARD, s) for s in told_steps]
        sample = xs[rng.choice(len(xs), size=min(30, len(xs)), replace=False)]
        window_rows = [r for r in rows if lo < r["step"] <= hi]
        windows.append(
            {
                "steps": f"{lo + 1}-{hi}",
                "successes": int(sum(r["success"] for r in window_rows)),
                "episodes_ended": int(sum(r["done"] for r in window_rows)),
                "approve": round(float((labels > 0).mean()), 3),
                "random_approve": round(float(np.mean(random_labels)), 3),
                "forward_approve": round(float(np.mean(forward)), 3),
                "backward_approve": round(float(np.mean(backward)), 3),
                "oracle_reaches": round(_oracle_reaches(oracle, probe_env, sample, 50), 3),
                "mean_x": round(float(xs[:, 0].mean()), 3),
                "mean_y": round(float(xs[:, 1].mean()), 3),
                "share_start_side": round(float((xs[:, 1] < -0.125).mean()), 3),
                "share_at_workspace_edge": round(
                    float(
                        (
                            (xs[:, 0] <= -0.195)
                            | (xs[:, 0] >= 0.145)
                            | (xs[:, 1] <= -0.295)
                            | (xs[:, 1] >= 0.295)
                        ).mean()
                    ),
                    3,
                ),
                "mean_action_norm": round(
                    float(
                        np.linalg.norm(np.stack([actions[s] for s in told_steps]), axis=1).mean()
                    ),
                    3,
                ),
                "mean_q_a": round(float(np.mean([told[s]["q_a"] for s in told_steps])), 3),
                "mean_q_star": round(float(np.mean([told[s]["q_star"] for s in told_steps])), 3),
            }
        )
    probe_env.close()
    out.mkdir(parents=True, exist_ok=True)
    with gzip.open(out / f"{algo}_seed{seed}_trace.csv.gz", "wt", newline="") as f:
        writer = csv.DictWriter(
            f, ["step", "x", "y", "ax", "ay", "q_a", "q_star", "label", "success", "done"]
        )
        writer.writeheader()
        for r in rows:
            s = r["step"]
            st, ac = states.get(s), actions.get(s)
            writer.writerow(
                {
                    "step": s,
                    "x": round(float(st[0]), 4) if st is not None else "",
                    "y": round(float(st[1]), 4) if st is not None else "",
                    "ax": round(float(ac[0]), 3) if ac is not None else "",
                    "ay": round(float(ac[1]), 3) if ac is not None else "",
                    "q_a": r["q_a"],
                    "q_star": r["q_star"],
                    "label": r["label"],
                    "success": r["success"],
                    "done": r["done"],
                }
            )
    return {"algo": algo, "seed": seed, "steps": steps, "windows": windows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", default="ef-100")
    parser.add_argument("--seeds", type=int, nargs="+", default=[5, 6])
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--out", type=Path, default=Path(f"results/evaluative/{TASK}/ef_trace"))
    parser.add_argument(
        "--oracle", type=Path, default=None, help="an oracle zip (default: the shipped one)"
    )
    args = parser.parse_args()
    summary = []
    for seed in args.seeds:
        summary.append(trace(args.algo, seed, args.steps, args.out, args.oracle))
        (args.out / f"{args.algo}_summary.json").write_text(json.dumps(summary, indent=1) + "\n")
        for w in summary[-1]["windows"]:
            print(args.algo, seed, w)


if __name__ == "__main__":
    main()

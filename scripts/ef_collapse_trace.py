"""Replay an EF run and trace what the synthetic human approves (why EF learning stalls).

Every EF condition of the Reaching-Sim sweep rises and then stops succeeding while the
oracle's share of +1 labels keeps growing (``scripts/fidelity_bins.py``). This replays
one EF run of a task (the sweep's settings: ``--preset <task>-10k --oracle-rule authors``,
2.5 / 25 per success on Reaching / Placing: each profile's ``sweep_reward_scale``) on seeds
that are *not* the reported ones and records, per
step: the state, the action, the oracle's Q*(s, a) and Q*(s, a*) (a* sampled, the
authors' rule), the label, success and episode end. Then, in windows of 500 steps, it
puts these questions to the oracle on the states the learner visited:

- ``approve``: the share of the learner's actions labelled +1;
- ``random_approve`` and ``<probe>_approve``: the share of uniformly random actions and
  of each probe action that the same rule labels +1 in those states (how much a label
  there tells apart). Reaching-Sim: ``forward`` (a full step towards the target, +y) and
  ``backward`` (a small step away). Placing-Sim: ``towards`` (a full step towards the
  point above the hoop, holding on), ``still`` (no motion, holding on), ``release``
  (opening the gripper there);
- ``oracle_reaches``: from a sample of those states (Placing: those holding the ball),
  whether the oracle's own deterministic policy succeeds within 50 steps (so the states
  are not dead ends).

    PYTHONPATH=. .venv/bin/python scripts/ef_collapse_trace.py --task reaching-sim \
        --algo ef-100 --seeds 5 6 --steps 4000

``--oracle ZIP`` replays with another synthetic human (e.g. one trained longer), to see
how much of the result the labels decide. Output: ``results/evaluative/<task>/ef_trace/``.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
import os
from pathlib import Path

import numpy as np

from sim.catalog import PLACING_SIM, REACHING_SIM

os.environ.setdefault("MUJOCO_GL", "egl")

WINDOW = 500


def _reaching_describe(xs: np.ndarray) -> dict:
    return {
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
    }


def _placing_goal() -> np.ndarray:
    """Above the hoop, clear of its no-entry column: where the oracle carries the ball."""
    from sim.placing import PlacingLayout

    layout = PlacingLayout()
    hx, hy, _ = layout.hoop_centre
    return np.array([hx, hy, layout.hoop_top + layout.zone_clearance + 0.02])


def _placing_towards(state: np.ndarray) -> np.ndarray:
    d = _placing_goal() - state[:3]
    return np.array([*(d / max(np.abs(d).max(), 1e-9)), 1.0], np.float32)  # keep holding


def _placing_describe(xs: np.ndarray) -> dict:
    return {
        "share_holding": round(float((xs[:, 3] > 0).mean()), 3),
        "mean_distance_to_above_hoop": round(
            float(np.linalg.norm(xs[:, :3] - _placing_goal(), axis=1).mean()), 3
        ),
        "mean_z": round(float(xs[:, 2].mean()), 3),
    }


# Per task: the state and action column names, probe actions (a function of the state:
# what the oracle is asked about besides the learner's own action), and a description
# of the visited states.
TASKS = {
    REACHING_SIM.name: {
        "state": ["x", "y"],
        "action": ["ax", "ay"],
        "probes": {
            # a full step towards the target (+y, 2.5 cm), a small one away (-y, 0.75 cm)
            "forward": lambda s: np.array([0.0, 1.0], np.float32),
            "backward": lambda s: np.array([0.0, -0.3], np.float32),
        },
        "describe": _reaching_describe,
    },
    PLACING_SIM.name: {
        "state": ["x", "y", "z", "g"],
        "action": ["ax", "ay", "az", "ag"],
        "probes": {
            # a full step towards the point above the hoop, holding on; staying put,
            # holding on; opening the gripper where it is (a drop unless above the hoop)
            "towards": _placing_towards,
            "still": lambda s: np.array([0.0, 0.0, 0.0, 1.0], np.float32),
            "release": lambda s: np.array([0.0, 0.0, 0.0, -1.0], np.float32),
        },
        "describe": _placing_describe,
    },
}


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


def _oracle_reaches(oracle, env, states: np.ndarray, horizon: int) -> float | None:
    """Share of ``states`` from which the oracle's deterministic policy succeeds (Placing:
    of the states holding the ball and outside the hoop's column; None if there are none)."""
    from sim.base import TaskError

    reached = tried = 0
    for s in states:
        env.reset(seed=0)
        dims = len(env.layout.workspace_low)
        lo, hi = env.layout.workspace_low, env.layout.workspace_high
        if len(s) > dims and s[dims] <= 0:  # Placing: the ball is not held
            continue
        try:
            env.place(np.clip(s[:dims], lo, hi))  # a measured state may sit mm past the edge
        except TaskError:  # inside the no-entry column
            continue
        tried += 1
        for _ in range(horizon):
            _, _, terminated, truncated, _ = env.step(oracle.best_action(env.state()))
            if terminated:
                reached += 1
                break
            if truncated:
                break
    return reached / tried if tried else None


def trace(
    task: str, algo: str, seed: int, steps: int, out: Path, oracle_path: Path | None = None
) -> dict:
    import torch as th

    import sim
    from experiments.evaluative.simulate import config_for, fidelity_spec, make_teacher
    from learners.evaluative.learner import build_learner

    spec = fidelity_spec(task, algo, seed, steps, out)
    if oracle_path is None:
        oracle = make_teacher(spec)
    else:  # another synthetic human (a check of the labels' part, not a sweep setting)
        from learners.evaluative.teachers import EFOracle

        oracle = EFOracle.load(oracle_path, rule="authors", seed=seed)
    learner = build_learner(task, algo, oracle, config_for(spec), seed=seed)
    kind = TASKS[task]
    policy = oracle.model.policy
    rows: list[dict] = []
    told: dict[int, dict] = {}
    states: dict[int, np.ndarray] = {}
    actions: dict[int, np.ndarray] = {}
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
        states[query.step] = np.asarray(query.state, np.float64)
        actions[query.step] = np.asarray(query.action, np.float64)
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

    learner.learn(steps, progress=on_step)
    oracle.evaluate = evaluate  # the probes below must not land in the trace

    probe_env = sim.make(task)
    rng = np.random.default_rng([seed, 0xC011])
    windows = []
    for lo in range(0, steps, WINDOW):
        hi = lo + WINDOW
        told_steps = [s for s in range(lo + 1, hi + 1) if s in states]
        if not told_steps:
            continue
        xs = np.stack([states[s] for s in told_steps])
        labels = np.array([told[s]["label"] for s in told_steps])
        dim = len(kind["action"])
        random_labels = [
            _approves(oracle, states[s], rng.uniform(-1, 1, size=dim), s) for s in told_steps
        ]
        probed = {
            name: float(
                np.mean([_approves(oracle, states[s], f(states[s]), s) for s in told_steps])
            )
            for name, f in kind["probes"].items()
        }
        sample = xs[rng.choice(len(xs), size=min(30, len(xs)), replace=False)]
        window_rows = [r for r in rows if lo < r["step"] <= hi]
        reached = _oracle_reaches(oracle, probe_env, sample, 50)
        windows.append(
            {
                "steps": f"{lo + 1}-{hi}",
                "successes": int(sum(r["success"] for r in window_rows)),
                "episodes_ended": int(sum(r["done"] for r in window_rows)),
                "approve": round(float((labels > 0).mean()), 3),
                "random_approve": round(float(np.mean(random_labels)), 3),
                **{f"{name}_approve": round(v, 3) for name, v in probed.items()},
                "oracle_reaches": None if reached is None else round(reached, 3),
                **kind["describe"](xs),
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
        names = kind["state"] + kind["action"]
        writer = csv.DictWriter(f, ["step", *names, "q_a", "q_star", "label", "success", "done"])
        writer.writeheader()
        for r in rows:
            step = r["step"]
            st, ac = states.get(step), actions.get(step)
            values = {}
            if st is not None:
                values.update(
                    {n: round(float(v), 4) for n, v in zip(kind["state"], st, strict=True)}
                )
                values.update(
                    {n: round(float(v), 3) for n, v in zip(kind["action"], ac, strict=True)}
                )
            writer.writerow(
                {
                    "step": step,
                    **values,
                    **{k: r[k] for k in ("q_a", "q_star", "label", "success", "done")},
                }
            )
    return {"task": task, "algo": algo, "seed": seed, "steps": steps, "windows": windows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default=REACHING_SIM.name, choices=sorted(TASKS))
    parser.add_argument("--algo", default="ef-100")
    parser.add_argument("--seeds", type=int, nargs="+", default=[5, 6])
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument(
        "--oracle", type=Path, default=None, help="an oracle zip (default: the shipped one)"
    )
    args = parser.parse_args()
    args.out = args.out or Path(f"results/evaluative/{args.task}/ef_trace")
    summary = []
    for seed in args.seeds:
        summary.append(trace(args.task, args.algo, seed, args.steps, args.out, args.oracle))
        (args.out / f"{args.algo}_summary.json").write_text(json.dumps(summary, indent=1) + "\n")
        for w in summary[-1]["windows"]:
            print(args.algo, seed, w)


if __name__ == "__main__":
    main()

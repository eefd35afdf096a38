"""Per-1,000-step view of the committed fidelity sweep: when each condition learned, and what
the synthetic human said meanwhile.

Reads ``results/evaluative/<task>/logs/<algo>_seed<k>.csv.gz`` (the sweep's per-step logs)
and writes ``results/evaluative/<task>/per_1k.csv``: per condition and 1,000-step window,
the mean over seeds of the reward earned (task units), successes, episodes ended and
the share of +1 among the labels given in that window; and ``per_1k.png`` (successes and
+1 share against steps, one line per condition). With ``--pairs`` it prints paired
t-tests of cumulative reward between conditions (scipy, the seeds paired); with
``--against OTHER`` it tests each condition against the same condition's runs in another
results folder (e.g. the same seeds under the other oracle rule).

    PYTHONPATH=. .venv/bin/python scripts/fidelity_bins.py --task reaching-sim \
        --pairs ef-25:ef-100 ef-25:ef-50
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

ALGOS = ("dref", "ef-100", "ef-50", "ef-25", "ef-match", "sac")


def per_run(path: Path, window: int) -> pd.DataFrame:
    """One run's per-window sums from its per-step log."""
    log = pd.read_csv(path)
    log["window"] = (log["step"] - 1) // window
    grouped = log.groupby("window")
    told = log[log["queried"] == 1]
    return pd.DataFrame(
        {
            "reward": grouped["reward"].sum(),
            "successes": grouped["success"].sum(),
            "episodes": grouped["done"].sum(),
            "labels": told.groupby("window")["label"].size(),
            "positive_share": told.groupby("window")["label"].apply(lambda x: (x > 0).mean()),
        }
    )


def table(task_dir: Path, algos: tuple[str, ...], window: int) -> pd.DataFrame:
    """Mean over seeds per condition and window (missing label windows: no labels asked)."""
    frames = []
    for algo in algos:
        runs = sorted((task_dir / "logs").glob(f"{algo}_seed*.csv.gz"))
        if not runs:
            continue
        parts = [per_run(p, window) for p in runs]
        stacked = pd.concat(parts, keys=range(len(parts)), names=["seed", "window"])
        mean = stacked.groupby("window").mean()
        mean.insert(0, "seeds", len(parts))
        mean.insert(0, "algo", algo)
        mean["labels"] = mean["labels"].fillna(0)
        frames.append(mean.reset_index())
    out = pd.concat(frames, ignore_index=True)
    out["from_step"] = out["window"] * window + 1
    out["to_step"] = (out["window"] + 1) * window
    cols = ["algo", "seeds", "from_step", "to_step", "reward", "successes", "episodes"]
    return out[[*cols, "labels", "positive_share"]].round(3)


def plot(rows: pd.DataFrame, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for algo, part in rows.groupby("algo", sort=False):
        x = part["to_step"]
        top.plot(x, part["successes"], marker="o", label=algo)
        # a share of fewer than 5 labels (DREF once it stops asking) is not drawn
        share = part["positive_share"].where(part["labels"] >= 5)
        bottom.plot(x, share, marker="o", label=algo)
    top.set_ylabel("successes per window")
    bottom.set_ylabel("share of +1 labels (>= 5 labels)")
    bottom.set_xlabel("step (end of window)")
    bottom.set_ylim(0, 1)
    top.legend(fontsize=8)
    top.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def finals(task_dir: Path, algo: str) -> dict[int, tuple[float, float]]:
    """Per seed, a condition's final cumulative reward and successes (from its per-step logs)."""
    out = {}
    for p in (task_dir / "logs").glob(f"{algo}_seed*.csv.gz"):
        seed = int(p.name.split("_seed")[1].split(".")[0])
        log = pd.read_csv(p)
        out[seed] = (float(log["reward"].sum()), float(log["success"].sum()))
    return out


def paired(task_dir: Path, a: str, b: str) -> str:
    """Paired t-test of the final cumulative reward, a - b, over the seeds both have."""
    from scipy import stats

    fa = {s: v[0] for s, v in finals(task_dir, a).items()}
    fb = {s: v[0] for s, v in finals(task_dir, b).items()}
    seeds = sorted(set(fa) & set(fb))
    d = np.array([fa[s] - fb[s] for s in seeds])
    t = stats.ttest_rel([fa[s] for s in seeds], [fb[s] for s in seeds])
    return (
        f"{a} - {b}: mean {d.mean():+.1f} (per seed {', '.join(f'{x:+.0f}' for x in d)}), "
        f"paired t({len(seeds) - 1}) = {t.statistic:.2f}, p = {t.pvalue:.3f}"
    )


def against(task_dir: Path, other_dir: Path, algo: str) -> str:
    """Paired t-test of the final cumulative reward and successes of ``algo``, this folder's
    runs minus another folder's (the same seeds; e.g. the same runs under another oracle rule)."""
    from scipy import stats

    fa, fb = finals(task_dir, algo), finals(other_dir, algo)
    seeds = sorted(set(fa) & set(fb))
    lines = []
    for i, what in enumerate(("cumulative reward", "successes")):
        a, b = [fa[s][i] for s in seeds], [fb[s][i] for s in seeds]
        d = np.subtract(a, b)
        t = stats.ttest_rel(a, b) if len(seeds) > 1 else None
        lines.append(
            f"{algo} {what}, {task_dir} - {other_dir}: mean {d.mean():+.1f} "
            f"(per seed {', '.join(f'{x:+.0f}' for x in d)}; seeds {seeds})"
            + (f", paired t({len(seeds) - 1}) = {t.statistic:.2f}, p = {t.pvalue:.3f}" if t else "")
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", required=True)
    parser.add_argument("--window", type=int, default=1000)
    parser.add_argument("--algos", nargs="+", default=list(ALGOS))
    parser.add_argument("--pairs", nargs="*", default=[], help="a:b condition pairs to test")
    parser.add_argument("--results", type=Path, default=Path("results/evaluative"))
    parser.add_argument(
        "--against",
        type=Path,
        default=None,
        help="another results folder: paired tests of each of --algos, this one's runs "
        "minus that one's, on the seeds both have",
    )
    args = parser.parse_args()
    task_dir = args.results / args.task
    rows = table(task_dir, tuple(args.algos), args.window)
    rows.to_csv(task_dir / "per_1k.csv", index=False)
    plot(rows, task_dir / "per_1k.png", f"{args.task}: per {args.window:,} steps, mean of seeds")
    with pd.option_context("display.width", 200, "display.max_rows", 500):
        print(rows.to_string(index=False))
    for pair in args.pairs:
        a, b = pair.split(":")
        print(paired(task_dir, a, b))
    if args.against is not None:
        for algo in args.algos:
            print(against(task_dir, args.against / args.task, algo))


if __name__ == "__main__":
    main()

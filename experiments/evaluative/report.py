"""Tables of a sweep beside the paper's figures, for RESULTS.md (``evaluative-report``)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd

from experiments.evaluative.plots import label
from learners.evaluative.config import ALGOS

# Cumulative training reward (5 seeds) and fraction of steps queried, from DESIGN.md
# (the authors' logged runs): Table 4 budgets, 150k / 100k / 100k steps.
PAPER = {
    "lunar-lander": {
        "dref": 19.1e3,
        "ef-100": 17.1e3,
        "ef-50": 14.2e3,
        "ef-25": 8.5e3,
        "sac": 6.5e3,
    },
    "reaching-sim": {
        "dref": 11.4e3,
        "ef-100": 11.4e3,
        "ef-50": 10.4e3,
        "ef-25": 9.6e3,
        "sac": 6.2e3,
    },
    "placing-sim": {
        "dref": 43.3e3,
        "ef-100": 43.6e3,
        "ef-50": 23.4e3,
        "ef-25": 23.7e3,
        "sac": 16.4e3,
    },
}
PAPER_DREF_QUERIED = {"lunar-lander": 0.063, "reaching-sim": 0.0156, "placing-sim": 0.084}
PAPER_QUERIED = {"ef-100": 1.0, "ef-50": 0.5, "ef-25": 0.25, "sac": 0.0}


def table(summary_csv: Path) -> str:
    """Markdown: per condition, mean +- sd over seeds of our figures, beside the paper's."""
    df = pd.read_csv(summary_csv)
    task = str(df["task"].iloc[0])
    lines = [
        "| condition | seeds | steps | cumulative reward (mean ± sd) | success rate of final policy"
        " | steps queried | paper: cumulative reward | paper: steps queried |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for algo in ALGOS:
        sub = df[df["algo"] == algo]
        if sub.empty:
            continue
        reward, success = sub["cumulative_reward"], sub["success_rate"]
        queried = sub["feedback_fraction"]
        if algo not in PAPER[task]:
            continue  # conditions the paper's table has no figure for: see the 10k tables
        paper_q = PAPER_DREF_QUERIED[task] if algo == "dref" else PAPER_QUERIED[algo]
        lines.append(
            f"| {label(algo)} | {len(sub)} | {int(sub['steps'].iloc[0])} "
            f"| {reward.mean():.1f} ± {reward.std(ddof=1) if len(sub) > 1 else 0:.1f} "
            f"| {success.mean():.2f} ± {success.std(ddof=1) if len(sub) > 1 else 0:.2f} "
            f"| {100 * queried.mean():.1f} % "
            f"| {PAPER[task][algo] / 1e3:.1f}k | {100 * paper_q:.2f} % |"
        )
    return "\n".join(lines)


def publish(runs_dir: Path, results_dir: Path, task: str) -> Path:
    """Copy a task's summary, curves and plots from a sweep folder into results/."""
    src, dst = runs_dir / task, results_dir / task
    if src.resolve() == dst.resolve():
        return dst / "summary.csv"  # the sweep ran in results/ itself
    dst.mkdir(parents=True, exist_ok=True)
    for name in ("summary.csv", "curves.csv", "cumulative_reward.png", "reward_vs_queries.png"):
        if (src / name).exists():
            shutil.copyfile(src / name, dst / name)
    return dst / "summary.csv"

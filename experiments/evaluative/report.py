"""Tables of a sweep beside the paper's figures, for RESULTS.md (``evaluative-report``)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd

from experiments.evaluative.paper import paper
from experiments.evaluative.plots import label
from learners.evaluative.config import ALGOS
from learners.evaluative.strategies import algorithm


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
        figures = paper(task)
        if figures is None or algo not in figures.cumulative_reward:
            continue  # conditions the paper's table has no figure for: see the 10k tables
        entry = algorithm(algo)
        paper_q = figures.dref_queried if entry.by_rank else entry.rate
        lines.append(
            f"| {label(algo)} | {len(sub)} | {int(sub['steps'].iloc[0])} "
            f"| {reward.mean():.1f} ± {reward.std(ddof=1) if len(sub) > 1 else 0:.1f} "
            f"| {success.mean():.2f} ± {success.std(ddof=1) if len(sub) > 1 else 0:.2f} "
            f"| {100 * queried.mean():.1f} % "
            f"| {figures.cumulative_reward[algo] / 1e3:.1f}k | {100 * paper_q:.2f} % |"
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

"""Plots of a simulation sweep: cumulative reward vs steps, and vs number of queries."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from learners.evaluative.config import ConfigError, algo_order  # noqa: E402
from learners.evaluative.strategies import algorithm  # noqa: E402


def label(algo: str) -> str:
    """How a condition is named in plots and tables: DREF, EF-25%, EF-match, SAC (its
    registry entry's ``label``; a condition outside the registry, ``sac-10``, as given)."""
    try:
        return algorithm(algo).label
    except ConfigError:
        return algo


def _algos(curves: pd.DataFrame) -> list[str]:
    return sorted(set(curves["algo"]), key=algo_order)


def _finish(fig: Any, ax: Any, path: Path, xlabel: str, title: str) -> Path:
    """Label, lay out, write and close one figure of a task."""
    ax.set(xlabel=xlabel, ylabel="cumulative training reward", title=title)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_task(curves_csv: Path, out_dir: Path) -> list[Path]:
    """Write ``cumulative_reward.png`` (mean +- sd over seeds) and ``reward_vs_queries.png``."""
    curves = pd.read_csv(curves_csv)
    if curves.empty:
        return []
    task = out_dir.name
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for algo in _algos(curves):
        per_step = curves[curves["algo"] == algo].groupby("step")["cumulative_reward"]
        mean, sd, n = per_step.mean(), per_step.std().fillna(0.0), per_step.count().max()
        ax.plot(mean.index, mean.values, label=f"{label(algo)} (n={n})")
        ax.fill_between(mean.index, mean - sd, mean + sd, alpha=0.2)
    paths = [_finish(fig, ax, out_dir / "cumulative_reward.png", "environment steps", task)]

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for k, algo in enumerate(_algos(curves)):
        sub = curves[curves["algo"] == algo]
        for i, (_, run) in enumerate(sub.groupby("seed")):
            ax.plot(
                run["queries"],
                run["cumulative_reward"],
                color=f"C{k % 10}",
                alpha=0.6,
                marker="o" if run["queries"].max() == 0 else None,
                markevery=[len(run) - 1] if run["queries"].max() == 0 else None,
                label=label(algo) if i == 0 else None,
            )
    xlabel = "labels used (number of answers)"
    paths.append(_finish(fig, ax, out_dir / "reward_vs_queries.png", xlabel, task))
    return paths
